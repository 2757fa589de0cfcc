#include <deal.II/base/index_set.h>
#include <deal.II/base/symmetric_tensor.h>

#include <deal.II/dofs/dof_renumbering.h>
#include <deal.II/dofs/dof_tools.h>

#include <deal.II/fe/fe_simplex_p.h>

#include <deal.II/lac/affine_constraints.templates.h>
#include <deal.II/lac/dynamic_sparsity_pattern.h>
#include <deal.II/lac/solver_control.h>
#include <deal.II/lac/trilinos_precondition.h>
#include <deal.II/lac/trilinos_solver.h>

#include <pfem/flow_solver.h>
#include <pfem/sparse_ldlt.h>
#include <pfem/worker_pool.h>

#include <Eigen/Dense>
#include <Eigen/SparseCholesky>
#include <Eigen/SparseLU>
#include <Epetra_CrsGraph.h>
#include <Epetra_CrsMatrix.h>
#include <Epetra_Map.h>
#include <Epetra_Vector.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <deque>
#include <numeric>
#include <sstream>

namespace PFEM
{
  namespace
  {
    unsigned int
    velocity_degree(const Discretisation discretisation)
    {
      return discretisation == Discretisation::p1p1_pspg ? 1 : 2;
    }



    /**
     * eps_dot = sqrt(2/3) |d'| with the deviator of the 3D tensor: in 2D the
     * out-of-plane entry of d' is -tr(d)/3 and counts in the norm.
     */
    template <int dim>
    double
    effective_strain_rate(const Tensor<2, dim> &velocity_gradient)
    {
      const SymmetricTensor<2, dim> d    = symmetrize(velocity_gradient);
      const double                  mean = trace(d) / 3.;

      double norm_squared = (3 - dim) * mean * mean;
      for (unsigned int i = 0; i < dim; ++i)
        for (unsigned int j = 0; j < dim; ++j)
          {
            const double deviator = d[i][j] - (i == j ? mean : 0.);
            norm_squared += deviator * deviator;
          }
      return std::sqrt(2. / 3. * norm_squared);
    }



    /// Every pair of vertices of a simplex is an edge; vertex(a) gives
    /// vertex a of n_vertices.
    template <typename VertexOf>
    double
    longest_edge(const unsigned int n_vertices, const VertexOf &vertex)
    {
      double longest_squared = 0.;
      for (unsigned int a = 0; a < n_vertices; ++a)
        for (unsigned int b = a + 1; b < n_vertices; ++b)
          longest_squared = std::max(longest_squared, vertex(a).distance_square(vertex(b)));
      return std::sqrt(longest_squared);
    }



    /// The deal.II wrapper hands out its Epetra matrix read-only. Changing
    /// values in place (no structural change) keeps the wrapper valid.
    Epetra_CrsMatrix &
    writable_epetra_matrix(TrilinosWrappers::SparseMatrix &matrix)
    {
      return const_cast<Epetra_CrsMatrix &>(matrix.trilinos_matrix());
    }



    /// A one-line description of an exception, without deal.II's file/line
    /// decoration.
    std::string
    describe(const std::exception &exception)
    {
      if (const auto *deal_ii_exception =
            dynamic_cast<const ExceptionBase *>(&exception))
        {
          std::ostringstream text;
          deal_ii_exception->print_info(text);
          // One line, single spaces.
          std::istringstream words(text.str());
          std::string        info, word;
          while (words >> word)
            info += (info.empty() ? "" : " ") + word;
          return info;
        }
      return exception.what();
    }



    /// Thrown by the solve when the assembled system is not finite.
    class NonFiniteSystem : public NumericalFailure
    {
    public:
      NonFiniteSystem()
        : NumericalFailure("the assembled system contains NaN or infinite values")
      {}
    };



    /**
     * The viscous form 2 mu (d(v):d(w) - div v div w / 3) on the velocity
     * DoFs of a cell whose n base functions have gradients G: add(i, j,
     * entry) for each pair of cell DoFs, where u[c * n + a] is the DoF of
     * component c and base function a. Symmetric: computed for b <= a and
     * mirrored.
     */
    template <int dim, typename Gradients, typename AddEntry>
    void
    for_each_viscous_entry(const unsigned int               n,
                           const Gradients                 &G,
                           const std::vector<unsigned int> &u,
                           const double                     mu,
                           AddEntry                       &&add)
    {
      for (unsigned int a = 0; a < n; ++a)
        for (unsigned int b = 0; b <= a; ++b)
          {
            const double laplacian = mu * (G[a] * G[b]);
            for (unsigned int c = 0; c < dim; ++c)
              for (unsigned int d = 0; d < dim; ++d)
                {
                  const double entry =
                    mu * (G[a][d] * G[b][c] - (2. / 3.) * G[a][c] * G[b][d]) +
                    (c == d ? laplacian : 0.);
                  add(u[c * n + a], u[d * n + b], entry);
                  if (b != a)
                    add(u[d * n + b], u[c * n + a], entry);
                }
          }
    }
  } // namespace



  /**
   * Anderson acceleration of the fixed-point map x -> G(x), where G(x) is
   * the solution of the system linearised at x (one Picard step). From
   * the last m pairs (x_j, G(x_j)) it forms the combination of the G(x_j)
   * whose combined residual G(x) - x is least in the least-squares sense.
   * Velocity and pressure residuals are weighted by the inverse norms of
   * the first Picard solution, so that neither dominates by its units.
   */
  class AndersonAcceleration
  {
  public:
    AndersonAcceleration(const unsigned int       depth,
                         const std::vector<bool> &is_velocity_dof)
      : depth(depth)
      , is_velocity_dof(is_velocity_dof)
    {}

    /**
     * A new solve. Pairs of another map are of no use: they are dropped
     * unless `key` (rho/dt of the step) is that of the solve they came
     * from. The last iterate is the last solve's, so the first pair of
     * this solve is formed within it.
     */
    void
    start_solve(const double key)
    {
      if (key != pairs_key)
        forget_pairs();
      pairs_key = key;
      forget_last_iterate();
    }

    void
    forget_pairs()
    {
      residual_differences.clear();
      image_differences.clear();
    }

    void
    forget_last_iterate()
    {
      previous_residual.reinit(0);
      previous_image.reinit(0);
    }

    bool
    has_pairs() const
    {
      return !residual_differences.empty();
    }

    /// The pairs, to move them to another mesh.
    AndersonVertexPairs
    pairs(const std::vector<types::global_dof_index> &vertex_dofs) const
    {
      AndersonVertexPairs result;
      result.weight_norms        = weight_norms;
      result.inertia_coefficient = pairs_key;
      const auto at_vertices     = [&](const Vector<double> &values) {
        std::vector<double> vertex_values(vertex_dofs.size(), 0.);
        for (std::size_t i = 0; i < vertex_dofs.size(); ++i)
          if (vertex_dofs[i] != numbers::invalid_dof_index)
            vertex_values[i] = values[vertex_dofs[i]];
        return vertex_values;
      };
      for (const auto &difference : residual_differences)
        result.residual_differences.push_back(at_vertices(difference));
      for (const auto &difference : image_differences)
        result.image_differences.push_back(at_vertices(difference));
      return result;
    }

    /// Pairs from another mesh, replacing these.
    void
    set_pairs(const AndersonVertexPairs                  &pairs,
              const std::vector<types::global_dof_index> &vertex_dofs)
    {
      set_weights(pairs.weight_norms);
      pairs_key = pairs.inertia_coefficient;
      forget_pairs();
      forget_last_iterate();
      const auto on_dofs = [&](const std::vector<double> &vertex_values) {
        Vector<double> values(is_velocity_dof.size());
        for (std::size_t i = 0; i < vertex_dofs.size(); ++i)
          if (vertex_dofs[i] != numbers::invalid_dof_index)
            values[vertex_dofs[i]] = vertex_values[i];
        return values;
      };
      for (const auto &difference : pairs.residual_differences)
        residual_differences.push_back(on_dofs(difference));
      for (const auto &difference : pairs.image_differences)
        image_differences.push_back(on_dofs(difference));
    }

    /// The next iterate, from the current one x and its Picard image g.
    Vector<double>
    next_iterate(const Vector<double> &x, const Vector<double> &g)
    {
      if (weight.size() == 0)
        set_weights(g);

      Vector<double> residual(g);
      residual -= x;
      residual.scale(weight);

      if (previous_residual.size() != 0)
        {
          Vector<double> residual_difference(residual);
          residual_difference -= previous_residual;
          Vector<double> image_difference(g);
          image_difference -= previous_image;
          residual_differences.push_back(std::move(residual_difference));
          image_differences.push_back(std::move(image_difference));
          if (residual_differences.size() > depth)
            {
              residual_differences.pop_front();
              image_differences.pop_front();
            }
        }
      previous_residual = residual;
      previous_image    = g;

      if (residual_differences.empty())
        return g;

      const Eigen::VectorXd gamma = mixing_coefficients(residual);
      Vector<double>        mixed(g);
      for (unsigned int j = 0; j < image_differences.size(); ++j)
        mixed.add(-gamma[j], image_differences[j]);
      return mixed;
    }

  private:
    void
    set_weights(const Vector<double> &g)
    {
      double velocity_norm = 0., pressure_norm = 0.;
      for (unsigned int i = 0; i < g.size(); ++i)
        (is_velocity_dof[i] ? velocity_norm : pressure_norm) += g[i] * g[i];
      set_weights({{std::sqrt(velocity_norm), std::sqrt(pressure_norm)}});
    }

    void
    set_weights(const std::array<double, 2> &norms)
    {
      weight_norms = norms;
      weight.reinit(is_velocity_dof.size());
      for (unsigned int i = 0; i < weight.size(); ++i)
        {
          const double norm = norms[is_velocity_dof[i] ? 0 : 1];
          weight[i]         = norm > 0. ? 1. / norm : 1.;
        }
    }

    /// gamma = argmin |residual - sum_j gamma_j residual_differences[j]|.
    /// The matrix and the QR's workspace are kept: no allocation per call.
    Eigen::VectorXd
    mixing_coefficients(const Vector<double> &residual)
    {
      const unsigned int n = residual.size();
      const unsigned int m = residual_differences.size();
      differences.resize(n, m);
      for (unsigned int j = 0; j < m; ++j)
        std::copy(residual_differences[j].begin(),
                  residual_differences[j].end(),
                  differences.col(j).data());
      const Eigen::Map<const Eigen::VectorXd> f(residual.begin(), n);
      return least_squares.compute(differences).solve(f);
    }

    const unsigned int         depth;
    const std::vector<bool>   &is_velocity_dof;
    Vector<double>             weight;
    std::array<double, 2>      weight_norms = {{0., 0.}};
    double                     pairs_key    = 0.;
    Vector<double>             previous_residual;
    Vector<double>             previous_image;
    std::deque<Vector<double>> residual_differences;
    std::deque<Vector<double>> image_differences;
    Eigen::MatrixXd                            differences;
    Eigen::ColPivHouseholderQR<Eigen::MatrixXd> least_squares;
  };



  template <int dim>
  FlowSolver<dim>::FlowSolver(const Parameters::FlowSolver &parameters,
                              const Rheology               &rheology)
    : parameters(parameters)
    , rheology(rheology)
    , fe(FE_SimplexP<dim>(velocity_degree(parameters.discretisation)),
         dim,
         FE_SimplexP<dim>(1),
         1)
    , mapping(FE_SimplexP<dim>(1))
    , quadrature(velocity_degree(parameters.discretisation) + 1)
  {
    const unsigned int n = fe.n_dofs_per_cell();
    AssertThrow(n <= max_dofs_per_cell, ExcMessage("raise FlowSolver::max_dofs_per_cell"));
    AssertThrow(velocity_degree(parameters.discretisation) != 1 ||
                  quadrature.size() <= max_quadrature_points,
                ExcMessage("raise FlowSolver::max_quadrature_points"));
    scratch.dof_indices.resize(n);
    scratch.dof_component.resize(n);
    for (unsigned int i = 0; i < n; ++i)
      scratch.dof_component[i] = fe.system_to_component_index(i).first;
    for (unsigned int i = 0; i < n; ++i)
      dof_base_function.push_back(fe.system_to_component_index(i).second);

    const unsigned int n_velocity = fe.base_element(0).n_dofs_per_cell();
    const unsigned int n_pressure = fe.base_element(1).n_dofs_per_cell();
    for (unsigned int c = 0; c < dim; ++c)
      for (unsigned int a = 0; a < n_velocity; ++a)
        scratch.velocity_dof.push_back(fe.component_to_system_index(c, a));
    for (unsigned int b = 0; b < n_pressure; ++b)
      scratch.pressure_dof.push_back(fe.component_to_system_index(dim, b));
    scratch.velocity_phi.resize(n_velocity);
    scratch.velocity_grad.resize(n_velocity);
    scratch.pressure_phi.resize(n_pressure);
    scratch.pressure_grad.resize(n_pressure);

    // The P1 base functions at the quadrature points and their reference
    // gradients, for the P1-P1 cells' affine geometry.
    const FiniteElement<dim> &p1 = fe.base_element(1);
    const unsigned int        n_q = quadrature.size();
    linear_shape_values.reinit(n_q, n_pressure);
    for (unsigned int q = 0; q < n_q; ++q)
      for (unsigned int a = 0; a < n_pressure; ++a)
        linear_shape_values(q, a) = p1.shape_value(a, quadrature.point(q));
    for (unsigned int a = 0; a < n_pressure; ++a)
      linear_reference_gradients.push_back(p1.shape_grad(a, Point<dim>()));

    scratch.quadrature_points.resize(n_q);
    scratch.viscosity.resize(n_q);
    scratch.explicit_force.resize(n_q);
    scratch.pspg_force.resize(n_q);
    scratch.previous_pressure.resize(n_q);
    scratch.body_force_values.resize(n_q, Vector<double>(dim));
    scratch.local_solution.reinit(n);
    scratch.local_previous_solution.reinit(n);
    scratch.matrix.reinit(n, n);
    scratch.rhs.reinit(n);
  }



  template <int dim>
  void
  FlowSolver<dim>::set_problem(const FlowProblem<dim> &flow_problem)
  {
    problem = flow_problem;
    if (eigen)
      eigen->factorised = false;

    const bool transient = problem.time_step > 0.;
    inertia_coefficient  = transient ? problem.density / problem.time_step : 0.;
    const double tau_time = parameters.pspg_time_scale > 0. ? parameters.pspg_time_scale :
                                                              problem.time_step;
    stabilisation_inertia = transient ? problem.density / tau_time : 0.;
    compressibility_coefficient =
      transient ? 1. / (problem.bulk_modulus * problem.time_step) : 0.;
    constant_body_force.reset();
    if (const auto *constant =
          dynamic_cast<const Functions::ConstantFunction<dim> *>(problem.body_force))
      {
        constant_body_force.emplace(dim);
        constant->vector_value(Point<dim>(), *constant_body_force);
      }

    // A new FEValues: an old one could take a moved cell for the unmoved
    // one it saw last and keep its stale mapping data. P1-P1 cells compute
    // their affine geometry themselves (compute_linear_cell_geometry()).
    fe_values.reset();
    if (velocity_degree(parameters.discretisation) == 1)
      return;
    UpdateFlags flags = update_values | update_gradients | update_JxW_values;
    if (problem.body_force != nullptr)
      flags |= update_quadrature_points;
    fe_values = std::make_unique<FEValues<dim>>(mapping, fe, quadrature, flags);
  }



  template <int dim>
  void
  FlowSolver<dim>::make_constraints()
  {
    constraints.clear();
    if (problem.make_constraints)
      problem.make_constraints(dof_handler, constraints);
    constraints.close();
  }



  template <int dim>
  void
  FlowSolver<dim>::reuse_mesh(const FlowProblem<dim> &flow_problem)
  {
    const auto n_constrained = constraints.n_constraints();
    set_problem(flow_problem);
    make_constraints();
    AssertThrow(constraints.n_constraints() == n_constrained,
                ExcMessage("reuse_mesh(): the constrained DoFs changed; call setup()"));
  }



  template <int dim>
  void
  FlowSolver<dim>::setup(const Triangulation<dim> &triangulation,
                         const FlowProblem<dim>   &flow_problem)
  {
    set_problem(flow_problem);
    step_anderson.reset();
    if (eigen)
      eigen->forget_pattern();

    dof_handler.reinit(triangulation);
    dof_handler.distribute_dofs(fe);
    linear_cell_dofs_stored = false;
    lagged_stabilisation.assign(triangulation.n_active_cells(), 0.);
    rows_sorted.reset();
    diagonal_positions.clear();
    row_partition = RowPartition();
    cell_entry_positions.assign(std::size_t(triangulation.n_active_cells()) *
                                  fe.n_dofs_per_cell() * fe.n_dofs_per_cell(),
                                unset_position);
    // KLU orders the matrix itself (AMD): renumbering only costs set-up time
    // there (measured). ILU needs a bandwidth-reducing order.
    if (parameters.linear_solver == LinearSolverKind::iterative)
      DoFRenumbering::Cuthill_McKee(dof_handler);

    is_velocity_dof.assign(dof_handler.n_dofs(), false);
    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        cell->get_dof_indices(scratch.dof_indices);
        for (unsigned int i = 0; i < scratch.dof_indices.size(); ++i)
          if (scratch.dof_component[i] < dim)
            is_velocity_dof[scratch.dof_indices[i]] = true;
      }

    if (parameters.linear_solver == LinearSolverKind::block_amg)
      block_amg.set_blocks(is_velocity_dof, dim);

    make_constraints();

    const IndexSet all_dofs = complete_index_set(dof_handler.n_dofs());
    first_equal_row.clear();
    if (constraints_are_dirichlet_only())
      reinit_system_matrix();
    else
      {
        DynamicSparsityPattern sparsity(dof_handler.n_dofs());
        DoFTools::make_sparsity_pattern(dof_handler,
                                        sparsity,
                                        constraints,
                                        /*keep_constrained_dofs=*/false);
        system_matrix.reinit(all_dofs, all_dofs, sparsity, MPI_COMM_WORLD);
      }
    system_rhs.reinit(all_dofs, MPI_COMM_WORLD);
    solution.reinit(all_dofs, MPI_COMM_WORLD);
    previous_solution.reinit(all_dofs, MPI_COMM_WORLD);
    dof_scaling.reinit(all_dofs, MPI_COMM_WORLD);

    current_values.reinit(dof_handler.n_dofs());
    previous_values.reinit(dof_handler.n_dofs());
    make_vertex_dof_table();
  }



  template <int dim>
  bool
  FlowSolver<dim>::constraints_are_dirichlet_only() const
  {
    const auto lines = constraints.get_lines();
    return std::all_of(lines.begin(), lines.end(), [](const auto &line) {
      return line.entries.empty();
    });
  }



  namespace
  {
    /**
     * The sparsity pattern of a system whose cell c couples the DoFs
     * dofs[cell_start[c]] ... dofs[cell_start[c + 1] - 1] with each other.
     * A DoF in no cell gets its diagonal only.
     */
    CompressedRows
    compressed_rows(const int                       n_dofs,
                    const std::vector<int>         &dofs,
                    const std::vector<std::size_t> &cell_start)
    {
      // The cells of each DoF.
      std::vector<int> cells_start(n_dofs + 1, 0);
      for (const int i : dofs)
        ++cells_start[i + 1];
      std::partial_sum(cells_start.begin(), cells_start.end(), cells_start.begin());
      std::vector<int> cells_of_dof(cells_start[n_dofs]);
      std::vector<int> next(cells_start.begin(), cells_start.end() - 1);
      for (std::size_t c = 0; c + 1 < cell_start.size(); ++c)
        for (std::size_t k = cell_start[c]; k < cell_start[c + 1]; ++k)
          cells_of_dof[next[dofs[k]]++] = c;
      const auto cells_equal_previous = [&](const int r) {
        return r > 0 && cells_start[r] > cells_start[r - 1] &&
               std::equal(cells_of_dof.begin() + cells_start[r - 1],
                          cells_of_dof.begin() + cells_start[r],
                          cells_of_dof.begin() + cells_start[r],
                          cells_of_dof.begin() + cells_start[r + 1]);
      };

      // Row r: the DoFs of the cells of r, each once. The DoFs of one node
      // (P1-P1: u_x, u_y, p) share their cells, hence their row.
      CompressedRows   rows;
      std::vector<int> last_row_of(n_dofs, -1);
      rows.row_start.assign(1, 0);
      rows.column.reserve(std::size_t(cells_start[n_dofs]) * 4);
      rows.first_equal_row.resize(n_dofs);
      auto &column = rows.column;
      for (int r = 0; r < n_dofs; ++r)
        {
          rows.first_equal_row[r] = r;
          if (cells_equal_previous(r))
            {
              column.insert(column.end(),
                            column.begin() + rows.row_start[r - 1],
                            column.begin() + rows.row_start[r]);
              rows.first_equal_row[r] = rows.first_equal_row[r - 1];
            }
          else
            {
              if (cells_start[r] == cells_start[r + 1])
                column.push_back(r);
              for (int k = cells_start[r]; k < cells_start[r + 1]; ++k)
                for (std::size_t l = cell_start[cells_of_dof[k]];
                     l < cell_start[cells_of_dof[k] + 1];
                     ++l)
                  if (last_row_of[dofs[l]] != r)
                    {
                      last_row_of[dofs[l]] = r;
                      column.push_back(dofs[l]);
                    }
              std::sort(column.begin() + rows.row_start.back(), column.end());
            }
          rows.row_start.push_back(column.size());
        }
      return rows;
    }
  } // namespace



  template <int dim>
  CompressedRows
  dirichlet_sparsity_pattern(const DoFHandler<dim>           &dof_handler,
                             const AffineConstraints<double> &constraints)
  {
    std::vector<types::global_dof_index> cell_dofs(dof_handler.get_fe().n_dofs_per_cell());
    std::vector<int>                     free_dofs;
    std::vector<std::size_t>             cell_start(1, 0);
    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        cell->get_dof_indices(cell_dofs);
        for (const auto i : cell_dofs)
          if (!constraints.is_constrained(i))
            free_dofs.push_back(i);
        cell_start.push_back(free_dofs.size());
      }
    return compressed_rows(dof_handler.n_dofs(), free_dofs, cell_start);
  }



  // Handed to Epetra as local indices (serial: local = global), the direct
  // pattern gives the same matrix as the general path, without its dynamic
  // pattern and global-to-local look-ups.
  template <int dim>
  void
  FlowSolver<dim>::reinit_system_matrix()
  {
    const int            n_dofs = dof_handler.n_dofs();
    CompressedRows       rows   = dirichlet_sparsity_pattern(dof_handler, constraints);
    first_equal_row             = std::move(rows.first_equal_row);

    std::vector<int> row_length(n_dofs);
    for (int r = 0; r < n_dofs; ++r)
      row_length[r] = rows.row_start[r + 1] - rows.row_start[r];
    const Epetra_Map map(n_dofs, 0, Utilities::Trilinos::comm_world());
    Epetra_CrsGraph  graph(Copy, map, map, row_length.data(), /*StaticProfile=*/true);
    for (int r = 0; r < n_dofs; ++r)
      AssertThrow(graph.InsertMyIndices(r, row_length[r], rows.column.data() + rows.row_start[r]) == 0,
                  ExcMessage("Epetra_CrsGraph::InsertMyIndices failed"));
    graph.FillComplete();
    graph.OptimizeStorage();
    Epetra_CrsMatrix layout(Copy, graph);
    layout.FillComplete();
    system_matrix.reinit(layout, /*copy_values=*/false);
  }



  template <int dim>
  void
  FlowSolver<dim>::set_previous_state(
    const std::vector<Tensor<1, dim>> &vertex_velocity,
    const std::vector<double>         &vertex_pressure,
    const EdgeVelocity<dim>           &edge_velocity)
  {
    AssertDimension(vertex_velocity.size(),
                    dof_handler.get_triangulation().n_vertices());
    AssertDimension(vertex_pressure.size(),
                    dof_handler.get_triangulation().n_vertices());

    const auto vertex_value = [&](const unsigned int vertex,
                                  const unsigned int component) {
      return component < dim ? vertex_velocity[vertex][component] :
                               vertex_pressure[vertex];
    };

    if (velocity_degree(parameters.discretisation) == 1)
      {
        // Every DoF sits on a vertex.
        constexpr unsigned int n_components = dim + 1;
        const unsigned int     n_vertices   = vertex_velocity.size();
        for (unsigned int vertex = 0; vertex < n_vertices; ++vertex)
          for (unsigned int c = 0; c < n_components; ++c)
            if (vertex_dof_table[vertex * n_components + c] != numbers::invalid_dof_index)
              previous_values[vertex_dof_table[vertex * n_components + c]] =
                vertex_value(vertex, c);
      }
    else
      for (const auto &cell : dof_handler.active_cell_iterators())
        {
          cell->get_dof_indices(scratch.dof_indices);
          for (unsigned int i = 0; i < scratch.dof_indices.size(); ++i)
            {
              const auto [component, index] = fe.system_to_component_index(i);
              double value;
              if (index < cell->n_vertices())
                value = vertex_value(cell->vertex_index(index), component);
              else
                {
                  // Quadratic velocity: one DoF per edge, after the vertices.
                  const auto         edge = cell->line(index - cell->n_vertices());
                  const unsigned int a = edge->vertex_index(0), b = edge->vertex_index(1);
                  Tensor<1, dim>     known;
                  value = (edge_velocity && edge_velocity(a, b, known)) ?
                            known[component] :
                            0.5 * (vertex_value(a, component) + vertex_value(b, component));
                }
              previous_values[scratch.dof_indices[i]] = value;
            }
        }

    current_values    = previous_values;
    previous_solution = previous_values;
    solution          = previous_values;
  }



  template <int dim>
  std::vector<std::pair<std::array<unsigned int, 2>, Tensor<1, dim>>>
  FlowSolver<dim>::edge_velocities() const
  {
    std::vector<std::pair<std::array<unsigned int, 2>, Tensor<1, dim>>> edges;
    if (parameters.discretisation != Discretisation::taylor_hood)
      return edges;
    std::vector<types::global_dof_index> dof_indices(fe.n_dofs_per_cell());
    std::vector<bool> done(dof_handler.get_triangulation().n_raw_lines(), false);
    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        cell->get_dof_indices(dof_indices);
        for (const unsigned int l : cell->line_indices())
          {
            const auto line = cell->line(l);
            if (done[line->index()])
              continue;
            done[line->index()] = true;
            Tensor<1, dim> velocity;
            for (unsigned int c = 0; c < dim; ++c)
              velocity[c] = current_values[dof_indices[fe.component_to_system_index(
                c, cell->n_vertices() + l)]];
            edges.push_back(
              {std::array<unsigned int, 2>{{line->vertex_index(0), line->vertex_index(1)}}, velocity});
          }
      }
    return edges;
  }



  template <int dim>
  void
  FlowSolver<dim>::extract_vertex_values(
    std::vector<Tensor<1, dim>> &vertex_velocity,
    std::vector<double>         &vertex_pressure) const
  {
    const unsigned int n_vertices =
      dof_handler.get_triangulation().n_vertices();
    vertex_velocity.assign(n_vertices, Tensor<1, dim>());
    vertex_pressure.assign(n_vertices, 0.);

    constexpr unsigned int                     n_components = dim + 1;
    const std::vector<types::global_dof_index> &dofs        = vertex_dof_table;
    for (unsigned int vertex = 0; vertex < n_vertices; ++vertex)
      {
        const types::global_dof_index *vertex_dof = &dofs[vertex * n_components];
        if (vertex_dof[0] == numbers::invalid_dof_index)
          continue; // in no cell
        for (unsigned int c = 0; c < dim; ++c)
          vertex_velocity[vertex][c] = current_values[vertex_dof[c]];
        vertex_pressure[vertex] = current_values[vertex_dof[dim]];
      }
  }



  template <int dim>
  void
  FlowSolver<dim>::evaluate_rheology(const FEValues<dim>  &cell_values,
                                     const Vector<double> &local_solution,
                                     std::vector<double>  &viscosity,
                                     std::vector<double>  *strain_rate) const
  {
    const unsigned int n_q = cell_values.n_quadrature_points;
    if (rheology.is_linear() && strain_rate == nullptr)
      {
        std::fill_n(viscosity.begin(),
                    n_q,
                    rheology.evaluate(RheologyInput()).viscosity);
        return;
      }

    for (unsigned int q = 0; q < n_q; ++q)
      {
        Tensor<2, dim> velocity_gradient;
        double         pressure = 0.;
        for (unsigned int i = 0; i < cell_values.dofs_per_cell; ++i)
          {
            const unsigned int component = scratch.dof_component[i];
            if (component < dim)
              velocity_gradient[component] +=
                local_solution[i] * cell_values.shape_grad(i, q);
            else
              pressure += local_solution[i] * cell_values.shape_value(i, q);
          }
        viscosity[q] = viscosity_at(velocity_gradient,
                                    pressure,
                                    cell_values.get_cell()->active_cell_index(),
                                    strain_rate ? &(*strain_rate)[q] : nullptr);
      }
  }



  template <int dim>
  double
  FlowSolver<dim>::viscosity_at(const Tensor<2, dim> &velocity_gradient,
                                const double          pressure,
                                const unsigned int    cell_index,
                                double               *strain_rate) const
  {
    const double rate = effective_strain_rate(velocity_gradient);
    if (strain_rate != nullptr)
      *strain_rate = rate;
    return viscosity_for(rate, pressure, cell_index);
  }



  template <int dim>
  double
  FlowSolver<dim>::viscosity_for(const double       strain_rate,
                                 const double       pressure,
                                 const unsigned int cell_index) const
  {
    RheologyInput input;
    input.pressure    = pressure;
    input.strain_rate = strain_rate;
    if (!cell_accumulated_strain.empty())
      input.accumulated_strain = cell_accumulated_strain[cell_index];
    return rheology.evaluate(input).viscosity;
  }



  template <int dim>
  double
  FlowSolver<dim>::stabilisation_parameter(const double h,
                                           const double mean_viscosity) const
  {
    if (parameters.discretisation != Discretisation::p1p1_pspg)
      return 0.;
    return 1. / (parameters.pspg_viscous_constant * mean_viscosity / (h * h) +
                 parameters.pspg_inertia_constant * stabilisation_inertia);
  }



  template <int dim>
  double
  FlowSolver<dim>::step_stabilisation_parameter(const unsigned int cell_index,
                                                const double       h,
                                                const double mean_viscosity)
  {
    if (!parameters.lag_stabilisation)
      return stabilisation_parameter(h, mean_viscosity);
    double &tau = lagged_stabilisation[cell_index];
    if (first_iteration)
      tau = stabilisation_parameter(h, mean_viscosity);
    return tau;
  }



  template <int dim>
  template <typename ShapeValue>
  void
  FlowSolver<dim>::evaluate_explicit_terms(const std::vector<Point<dim>> &points,
                                           const ShapeValue              &shape_value)
  {
    const unsigned int n_q = quadrature.size();
    const unsigned int n   = scratch.dof_indices.size();

    if (constant_body_force)
      std::fill(scratch.body_force_values.begin(),
                scratch.body_force_values.end(),
                *constant_body_force);
    else if (problem.body_force != nullptr)
      problem.body_force->vector_value_list(points, scratch.body_force_values);
    for (unsigned int q = 0; q < n_q; ++q)
      {
        Tensor<1, dim> &force = scratch.explicit_force[q];
        for (unsigned int c = 0; c < dim; ++c)
          force[c] = problem.body_force ? scratch.body_force_values[q][c] : 0.;
        scratch.pspg_force[q]        = force;
        scratch.previous_pressure[q] = 0.;
        if (inertia_coefficient == 0. && compressibility_coefficient == 0.)
          continue;
        for (unsigned int i = 0; i < n; ++i)
          {
            const double value = scratch.local_previous_solution[i] * shape_value(i, q);
            if (scratch.dof_component[i] < dim)
              force[scratch.dof_component[i]] += inertia_coefficient * value;
            else
              scratch.previous_pressure[q] += value;
          }
        // The PSPG residual includes rho/dt (v - v_n) only if asked to.
        if (parameters.pspg_inertia_residual)
          scratch.pspg_force[q] = force;
      }
  }



  template <int dim>
  void
  FlowSolver<dim>::load_shape_functions(const unsigned int q)
  {
    const FEValues<dim> &values = *fe_values;
    for (unsigned int a = 0; a < scratch.velocity_phi.size(); ++a)
      {
        scratch.velocity_phi[a] =
          values.shape_value(scratch.velocity_dof[a], q);
        scratch.velocity_grad[a] =
          values.shape_grad(scratch.velocity_dof[a], q);
      }
    for (unsigned int b = 0; b < scratch.pressure_phi.size(); ++b)
      {
        scratch.pressure_phi[b] =
          values.shape_value(scratch.pressure_dof[b], q);
        scratch.pressure_grad[b] =
          values.shape_grad(scratch.pressure_dof[b], q);
      }
  }



  template <int dim>
  void
  FlowSolver<dim>::add_gradient_terms(const double viscosity_weight,
                                      const double stabilisation_weight)
  {
    FullMatrix<double> &matrix = scratch.matrix;
    const unsigned int  n_v    = scratch.velocity_phi.size();
    const auto         &u      = scratch.velocity_dof;
    const auto         &p      = scratch.pressure_dof;
    const auto         &Gv     = scratch.velocity_grad;
    const auto         &Gp     = scratch.pressure_grad;
    const double        mu     = viscosity_weight;

    if (mu != 0.)
      for_each_viscous_entry<dim>(
        n_v, Gv, u, mu, [&matrix](const unsigned int i, const unsigned int j, const double entry) {
          matrix(i, j) += entry;
        });

    // PSPG: -tau grad p . grad q
    if (stabilisation_weight != 0.)
      for (unsigned int a = 0; a < p.size(); ++a)
        for (unsigned int b = 0; b < p.size(); ++b)
          matrix(p[a], p[b]) -= stabilisation_weight * (Gp[a] * Gp[b]);
  }



  template <int dim>
  void
  FlowSolver<dim>::add_value_terms(const unsigned int q,
                                   const double       dx,
                                   const double       tau)
  {
    FullMatrix<double>   &matrix          = scratch.matrix;
    Vector<double>       &rhs             = scratch.rhs;
    const unsigned int    n_v             = scratch.velocity_phi.size();
    const unsigned int    n_p             = scratch.pressure_phi.size();
    const auto           &u               = scratch.velocity_dof;
    const auto           &p               = scratch.pressure_dof;
    const auto           &Nv              = scratch.velocity_phi;
    const auto           &Gv              = scratch.velocity_grad;
    const auto           &Np              = scratch.pressure_phi;
    const auto           &Gp              = scratch.pressure_grad;
    const double          inertia         = inertia_coefficient * dx;
    const double          pspg_inertia    = pspg_inertia_coefficient() * dx;
    const double          compressibility = compressibility_coefficient * dx;
    const Tensor<1, dim> &force           = scratch.explicit_force[q];
    const Tensor<1, dim> &pspg_force      = scratch.pspg_force[q];

    for (unsigned int a = 0; a < n_v; ++a)
      {
        // rho/dt v.w
        if (inertia != 0.)
          for (unsigned int b = 0; b < n_v; ++b)
            {
              const double mass = inertia * Nv[a] * Nv[b];
              for (unsigned int c = 0; c < dim; ++c)
                matrix(u[c * n_v + a], u[c * n_v + b]) += mass;
            }

        // -p div w, and -q div v - tau rho/dt v . grad q
        for (unsigned int b = 0; b < n_p; ++b)
          for (unsigned int c = 0; c < dim; ++c)
            {
              const double divergence = Np[b] * Gv[a][c] * dx;
              matrix(u[c * n_v + a], p[b]) -= divergence;
              matrix(p[b], u[c * n_v + a]) -=
                divergence + tau * pspg_inertia * Nv[a] * Gp[b][c];
            }

        for (unsigned int c = 0; c < dim; ++c)
          rhs(u[c * n_v + a]) += Nv[a] * force[c] * dx;
      }

    // -(1/(kappa dt)) p q and the right-hand sides of the mass equation
    for (unsigned int a = 0; a < n_p; ++a)
      {
        if (compressibility != 0.)
          for (unsigned int b = 0; b < n_p; ++b)
            matrix(p[a], p[b]) -= compressibility * Np[a] * Np[b];
        rhs(p[a]) -= compressibility * scratch.previous_pressure[q] * Np[a] +
                     tau * (pspg_force * Gp[a]) * dx +
                     problem.volumetric_strain_rate * Np[a] * dx;
      }
  }



  template <int dim>
  void
  FlowSolver<dim>::assemble_cell_system(
    const typename DoFHandler<dim>::active_cell_iterator &cell)
  {
    const FEValues<dim> &values = *fe_values;
    const unsigned int   n_q    = values.n_quadrature_points;

    evaluate_rheology(values,
                      scratch.local_solution,
                      scratch.viscosity,
                      nullptr);
    double viscosity_integral = 0., measure = 0.;
    for (unsigned int q = 0; q < n_q; ++q)
      {
        viscosity_integral += scratch.viscosity[q] * values.JxW(q);
        measure += values.JxW(q);
      }
    if (!std::isfinite(viscosity_integral))
      throw NumericalFailure("the rheology gave a non-finite viscosity");
    const double tau = step_stabilisation_parameter(cell->active_cell_index(),
                                                    longest_edge(cell->n_vertices(),
                                                                 [&cell](const unsigned int a) {
                                                                   return cell->vertex(a);
                                                                 }),
                                                    viscosity_integral / measure);
    evaluate_explicit_terms(values.get_quadrature_points(),
                            [&values](const unsigned int i, const unsigned int q) {
                              return values.shape_value(i, q);
                            });

    scratch.matrix = 0.;
    scratch.rhs    = 0.;
    for (unsigned int q = 0; q < n_q; ++q)
      {
        load_shape_functions(q);
        const double dx = values.JxW(q);
        add_value_terms(q, dx, tau);
        add_gradient_terms(scratch.viscosity[q] * dx, tau * dx);
      }
  }



  // @sect4{P1-P1 cells without FEValues}
  //
  // A P1 simplex is its own affine image of the reference cell, x = x_0 +
  // J xi with J = sum_a x_a (grad_xi phi_a)^T, so the shape gradients are
  // J^-T grad_xi phi_a on the whole cell, JxW = |det J| w_q, and the shape
  // values at the quadrature points are the reference ones. That is what
  // FEValues computes for this mapping, without its per-cell set-up.
  template <int dim>
  void
  FlowSolver<dim>::compute_linear_cell_geometry(const std::vector<Point<dim>> &vertices,
                                                LinearCell                    &data,
                                                double                        *JxW)
  {
    constexpr unsigned int    n = LinearCell::n;
    std::array<Point<dim>, n> vertex;
    Tensor<2, dim>            jacobian;
    for (unsigned int a = 0; a < n; ++a)
      {
        vertex[a] = vertices[data.vertices[a]];
        jacobian += outer_product(vertex[a], linear_reference_gradients[a]);
      }
    const double         det     = determinant(jacobian);
    const Tensor<2, dim> inverse = invert(jacobian);
    for (unsigned int a = 0; a < n; ++a)
      data.gradient[a] = linear_reference_gradients[a] * inverse;
    const bool need_points = problem.body_force != nullptr && !constant_body_force;
    for (unsigned int q = 0; q < quadrature.size(); ++q)
      {
        JxW[q] = std::abs(det) * quadrature.weight(q);
        if (need_points)
          {
            scratch.quadrature_points[q] = Point<dim>();
            for (unsigned int a = 0; a < n; ++a)
              scratch.quadrature_points[q] += linear_shape_values(q, a) * vertex[a];
          }
      }
    data.longest_edge = longest_edge(n, [&vertex](const unsigned int a) { return vertex[a]; });
  }



  template <int dim>
  void
  FlowSolver<dim>::store_linear_cell_dofs()
  {
    constexpr unsigned int n = LinearCell::n;
    linear_cells.resize(dof_handler.get_triangulation().n_active_cells());
    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        LinearCell &data = linear_cells[cell->active_cell_index()];
        cell->get_dof_indices(scratch.dof_indices);
        std::copy(scratch.dof_indices.begin(), scratch.dof_indices.end(), data.dofs.begin());
        for (unsigned int i = 0; i < n * dim; ++i)
          data.velocity_dofs[i] = data.dofs[scratch.velocity_dof[i]];
        for (unsigned int a = 0; a < n; ++a)
          {
            data.pressure_dofs[a] = data.dofs[scratch.pressure_dof[a]];
            data.vertices[a]      = cell->vertex_index(a);
          }
        data.has_constrained_dof =
          std::any_of(data.dofs.begin(), data.dofs.end(), [this](const auto i) {
            return constraints.is_constrained(i);
          });
      }
    linear_cell_dofs_stored = true;
  }



  // evaluate_explicit_terms() on a P1-P1 cell with a constant body force:
  // the same sums, read from previous_values through the cell's DoFs.
  template <int dim>
  void
  FlowSolver<dim>::evaluate_linear_explicit_terms(const LinearCell &data,
                                                  LinearCellForces &forces) const
  {
    constexpr unsigned int n        = LinearCell::n;
    const bool             previous = inertia_coefficient != 0. || compressibility_coefficient != 0.;
    std::array<double, n * dim> velocity;
    std::array<double, n>       pressure;
    if (previous)
      for (unsigned int a = 0; a < n; ++a)
        {
          for (unsigned int c = 0; c < dim; ++c)
            velocity[c * n + a] = previous_values[data.velocity_dofs[c * n + a]];
          pressure[a] = previous_values[data.pressure_dofs[a]];
        }
    for (unsigned int q = 0; q < quadrature.size(); ++q)
      {
        Tensor<1, dim> &force = forces.explicit_force[q];
        for (unsigned int c = 0; c < dim; ++c)
          force[c] = (*constant_body_force)[c];
        forces.pspg_force[q]        = force;
        forces.previous_pressure[q] = 0.;
        if (!previous)
          continue;
        for (unsigned int a = 0; a < n; ++a)
          {
            const double phi = linear_shape_values(q, a);
            for (unsigned int c = 0; c < dim; ++c)
              force[c] += inertia_coefficient * (velocity[c * n + a] * phi);
            forces.previous_pressure[q] += pressure[a] * phi;
          }
        if (parameters.pspg_inertia_residual)
          forces.pspg_force[q] = force;
      }
  }



  template <int dim>
  void
  FlowSolver<dim>::compute_linear_cells()
  {
    linear_cell_JxW.resize(dof_handler.get_triangulation().n_active_cells() * quadrature.size());
    // The DoFs, and which are constrained, stay on a kept mesh (reuse_mesh()).
    if (!linear_cell_dofs_stored)
      store_linear_cell_dofs();
    // A body force function is evaluated through the scratch: one thread.
    if (constant_body_force)
      for_each_cell_block(
        [this](const unsigned int begin, const unsigned int end) { compute_linear_cells(begin, end); });
    else
      compute_linear_cells(0, linear_cells.size());
    distribute_volume_correction();
  }



  template <int dim>
  void
  FlowSolver<dim>::compute_linear_cells(const unsigned int begin, const unsigned int end)
  {
    constexpr unsigned int n   = LinearCell::n;
    const unsigned int     n_q = quadrature.size();
    const auto shape_value = [this](const unsigned int i, const unsigned int q) {
      return linear_shape_values(q, dof_base_function[i]);
    };
    const std::vector<Point<dim>> &vertices = dof_handler.get_triangulation().get_vertices();
    const bool                     need_previous =
      inertia_coefficient != 0. || compressibility_coefficient != 0.;
    LinearCellForces forces;
    for (unsigned int index = begin; index < end; ++index)
      {
        LinearCell &data = linear_cells[index];
        double     *JxW  = &linear_cell_JxW[index * n_q];
        compute_linear_cell_geometry(vertices, data, JxW);
        if (constant_body_force)
          evaluate_linear_explicit_terms(data, forces);
        else
          {
            if (need_previous)
              for (unsigned int i = 0; i < data.dofs.size(); ++i)
                scratch.local_previous_solution[i] = previous_values[data.dofs[i]];
            evaluate_explicit_terms(scratch.quadrature_points, shape_value);
            for (unsigned int q = 0; q < n_q; ++q)
              {
                forces.explicit_force[q]    = scratch.explicit_force[q];
                forces.pspg_force[q]        = scratch.pspg_force[q];
                forces.previous_pressure[q] = scratch.previous_pressure[q];
              }
          }

        data.pspg_force_integral = Tensor<1, dim>();
        for (unsigned int a = 0; a < n; ++a)
          {
            data.mean[a]                     = 0.;
            data.previous_pressure_moment[a] = 0.;
            data.force_moment[a]             = Tensor<1, dim>();
            for (unsigned int b = 0; b < n; ++b)
              data.mass[a][b] = 0.;
          }
        for (unsigned int q = 0; q < n_q; ++q)
          {
            const double          dx    = JxW[q];
            const Tensor<1, dim> &force = forces.explicit_force[q];
            data.pspg_force_integral += dx * forces.pspg_force[q];
            for (unsigned int a = 0; a < n; ++a)
              {
                const double phi_a = linear_shape_values(q, a);
                data.mean[a] += dx * phi_a;
                data.force_moment[a] += (dx * phi_a) * force;
                data.previous_pressure_moment[a] += dx * phi_a * forces.previous_pressure[q];
                for (unsigned int b = 0; b < n; ++b)
                  data.mass[a][b] += dx * phi_a * linear_shape_values(q, b);
              }
          }
      }
  }



  // The volume correction of the step program imposes a mean rate s on
  // div v. Uniform, it sets cells that would be at rest moving at s, which
  // exceeds eps_min by far (s = 0.1 /s for an excess of 1e-3 over T =
  // 0.01 s) and so brings them to yield. Shared out by strain rate, cell K
  // gets eps_K r with r = s / (area-mean eps), clipped to [-1, 1]: no cell
  // compacts faster than it deforms, and a deposit at rest is left alone.
  template <int dim>
  void
  FlowSolver<dim>::distribute_volume_correction()
  {
    const double s = problem.volumetric_strain_rate;
    if (!problem.volume_correction_by_strain_rate || s == 0.)
      {
        for (LinearCell &cell : linear_cells)
          cell.volume_source = s;
        return;
      }
    std::vector<double> rate(linear_cells.size());
    double              rate_integral = 0., area = 0.;
    for (unsigned int c = 0; c < linear_cells.size(); ++c)
      {
        const LinearCell &data = linear_cells[c];
        rate[c] = effective_strain_rate(linear_cell_velocity_gradient(c, previous_values));
        const double measure  = std::accumulate(data.mean, data.mean + LinearCell::n, 0.); // |K|
        rate_integral        += rate[c] * measure;
        area                 += measure;
      }
    const double ratio =
      rate_integral > 0. ? std::clamp(s * area / rate_integral, -1., 1.) : 0.;
    for (unsigned int c = 0; c < linear_cells.size(); ++c)
      linear_cells[c].volume_source = ratio * rate[c];
  }



  template <int dim>
  Tensor<2, dim>
  FlowSolver<dim>::linear_cell_velocity_gradient(const unsigned int    cell_index,
                                                 const Vector<double> &values) const
  {
    constexpr unsigned int n    = LinearCell::n;
    const LinearCell      &data = linear_cells[cell_index];
    Tensor<2, dim>         velocity_gradient;
    for (unsigned int a = 0; a < n; ++a)
      for (unsigned int c = 0; c < dim; ++c)
        velocity_gradient[c] += values[data.velocity_dofs[c * n + a]] * data.gradient[a];
    return velocity_gradient;
  }



  // The viscosity at the quadrature points, as evaluate_rheology() would
  // compute it, with each cell's constant gradients. The velocity gradients
  // and strain rates come first, in a short loop over all cells, whose
  // divisions and square roots the processor then overlaps.
  template <int dim>
  void
  FlowSolver<dim>::compute_linear_cell_viscosities()
  {
    linear_cell_viscosities.resize(linear_cells.size());
    for_each_cell_block([this](const unsigned int begin, const unsigned int end) {
      compute_linear_cell_viscosities(begin, end);
    });
  }



  template <int dim>
  void
  FlowSolver<dim>::compute_linear_cell_viscosities(const unsigned int begin,
                                                   const unsigned int end)
  {
    constexpr unsigned int n   = LinearCell::n;
    const unsigned int     n_q = quadrature.size();
    std::fill(linear_cell_viscosities.begin() + begin,
              linear_cell_viscosities.begin() + end,
              LinearCellViscosity());
    if (!rheology.is_linear())
      for (unsigned int c = begin; c < end; ++c)
        {
          LinearCellViscosity &result = linear_cell_viscosities[c];
          result.velocity_gradient    = linear_cell_velocity_gradient(c, current_values);
          result.strain_rate          = effective_strain_rate(result.velocity_gradient);
        }

    for (unsigned int c = begin; c < end; ++c)
      {
        LinearCellViscosity &result = linear_cell_viscosities[c];
        const double        *JxW    = &linear_cell_JxW[c * n_q];
        if (rheology.is_linear())
          for (unsigned int q = 0; q < n_q; ++q)
            {
              result.integral += rheology.evaluate(RheologyInput()).viscosity * JxW[q];
              result.measure += JxW[q];
            }
        else
          {
            RheologyInput input;
            input.strain_rate = result.strain_rate;
            if (!cell_accumulated_strain.empty())
              input.accumulated_strain = cell_accumulated_strain[c];
            std::array<double, n> nodal_pressure;
            for (unsigned int a = 0; a < n; ++a)
              nodal_pressure[a] = current_values[linear_cells[c].pressure_dofs[a]];
            std::array<double, max_quadrature_points>            pressure;
            std::array<ViscosityResponse, max_quadrature_points> response;
            for (unsigned int q = 0; q < n_q; ++q)
              {
                pressure[q] = 0.;
                for (unsigned int a = 0; a < n; ++a)
                  pressure[q] += nodal_pressure[a] * linear_shape_values(q, a);
              }
            rheology.evaluate_at_pressures(input, pressure.data(), n_q, response.data());
            for (unsigned int q = 0; q < n_q; ++q)
              {
                result.integral += response[q].viscosity * JxW[q];
                result.derivative_integral += response[q].d_viscosity_d_strain_rate * JxW[q];
                result.measure += JxW[q];
              }
          }
        if (!std::isfinite(result.integral))
          throw NumericalFailure("the rheology gave a non-finite viscosity");
        // tau_K of this solve (lagged over its iterations if so set).
        if (first_iteration && parameters.lag_stabilisation)
          step_stabilisation_parameter(c,
                                       linear_cells[c].longest_edge,
                                       result.integral / result.measure);
      }
  }



  // @sect4{The Newton term}
  //
  // With sigma' = 2 mu(eps_dot) d' and eps_dot^2 = 2/3 <d, d>, where <a, b>
  // is the product of the (plane-strain, 3d) deviators, the derivative of
  // the viscous form in the direction dv adds
  //   (4/3) (mu' / eps_dot) <d, d(dv)> <d, d(w)>,
  // a rank-one term per P1 cell. The tangent 2 mu <x, x> plus this term is
  // positive semi-definite as long as eps_dot mu' >= -mu, which every law
  // here satisfies; the integral of mu' is clipped to that bound to be
  // safe. With the pressure in mu lagged, the matrix stays symmetric.
  template <int dim>
  void
  FlowSolver<dim>::add_linear_tangent_block(const unsigned int         cell_index,
                                            const LinearCellViscosity &viscosity,
                                            const SystemArrays        &arrays)
  {
    constexpr unsigned int n    = LinearCell::n;
    const LinearCell      &data = linear_cells[cell_index];
    const double           rate = viscosity.strain_rate;
    if (rate == 0.)
      return;
    const double derivative = std::max(viscosity.derivative_integral, -viscosity.integral / rate);
    const double weight     = parameters.newton_fraction * (4. / 3.) * derivative / rate;

    // g_(a,c) = <d, d(phi_a e_c)> = (d grad phi_a)_c - tr(d)/3 (grad phi_a)_c
    const SymmetricTensor<2, dim>  d     = symmetrize(viscosity.velocity_gradient);
    const double                   third = trace(d) / 3.;
    const auto                    &u     = scratch.velocity_dof;
    std::array<double, n * dim>    g;
    double                         g_dot_iterate = 0.;
    for (unsigned int a = 0; a < n; ++a)
      {
        const Tensor<1, dim> dg = d * data.gradient[a] - third * data.gradient[a];
        for (unsigned int c = 0; c < dim; ++c)
          {
            g[c * n + a] = dg[c];
            g_dot_iterate += dg[c] * current_values[data.dofs[u[c * n + a]]];
          }
      }

    std::copy(data.dofs.begin(), data.dofs.end(), scratch.dof_indices.begin());
    scratch.matrix = 0.;
    scratch.rhs    = 0.;
    for (unsigned int i = 0; i < n * dim; ++i)
      {
        for (unsigned int j = 0; j < n * dim; ++j)
          scratch.matrix(u[i], u[j]) = weight * g[i] * g[j];
        scratch.rhs(u[i]) = weight * g[i] * g_dot_iterate;
      }
    add_cell_to_system(cell_index, data.has_constrained_dof, arrays);
  }



  template <int dim>
  typename FlowSolver<dim>::LinearCellViscosity
  FlowSolver<dim>::assemble_linear_cell(const unsigned int cell_index,
                                        const bool         with_viscous_block)
  {
    const LinearCell &data = linear_cells[cell_index];
    std::copy(data.dofs.begin(), data.dofs.end(), scratch.dof_indices.begin());
    const LinearCellViscosity &viscosity = linear_cell_viscosities[cell_index];
    const double               tau       = step_stabilisation_parameter(cell_index,
                                                    data.longest_edge,
                                                    viscosity.integral / viscosity.measure);
    scratch.matrix = 0.;
    scratch.rhs    = 0.;
    add_linear_element_terms(data,
                             with_viscous_block ? viscosity.integral : 0.,
                             viscosity.measure,
                             tau);
    return viscosity;
  }



  template <int dim>
  bool
  FlowSolver<dim>::uses_newton_term() const
  {
    return parameters.newton_fraction > 0. && !rheology.is_linear() &&
           velocity_degree(parameters.discretisation) == 1;
  }



  template <int dim>
  bool
  FlowSolver<dim>::reassembles_viscous_part_only() const
  {
    return parameters.reassemble_viscous_only && parameters.lag_stabilisation &&
           velocity_degree(parameters.discretisation) == 1 && !rheology.is_linear();
  }



  template <int dim>
  void
  FlowSolver<dim>::assemble_linear_system_by_parts(const SystemArrays &arrays)
  {
    const std::size_t n_dofs = dof_handler.n_dofs();
    if (first_iteration)
      {
        fixed_matrix_values.resize(arrays.row_start[n_dofs]);
        fixed_rhs_values.resize(n_dofs);
      }
    // Each thread: the rows of its range, from its cells in ascending order
    // (one range with the Newton term, which goes through the scratch).
    const bool newton_term = uses_newton_term();
    for_each_row_range([&](const RowRange &rows, const unsigned int t) {
      const int first = arrays.row_start[rows.begin], last = arrays.row_start[rows.end];
      double   *fixed_value = fixed_matrix_values.data(), *fixed_rhs = fixed_rhs_values.data();
      if (first_iteration)
        {
          // Every term but the viscous block, with tau_K of this iterate.
          std::fill(arrays.value + first, arrays.value + last, 0.);
          std::fill(arrays.rhs + rows.begin, arrays.rhs + rows.end, 0.);
          for (const auto &cell : row_partition.cells[t])
            add_linear_cell_without_viscous_block(cell.index, arrays, rows, cell.inside);
          std::copy(arrays.value + first, arrays.value + last, fixed_value + first);
          std::copy(arrays.rhs + rows.begin, arrays.rhs + rows.end, fixed_rhs + rows.begin);
        }
      else
        {
          std::copy(fixed_value + first, fixed_value + last, arrays.value + first);
          std::copy(fixed_rhs + rows.begin, fixed_rhs + rows.end, arrays.rhs + rows.begin);
        }
      for (const auto &cell : row_partition.cells[t])
        {
          const LinearCellViscosity &viscosity = linear_cell_viscosities[cell.index];
          add_linear_viscous_block(cell.index, viscosity.integral, arrays, rows, cell.inside);
          if (newton_term)
            add_linear_tangent_block(cell.index, viscosity, arrays);
        }
    });
  }



  template <int dim>
  void
  FlowSolver<dim>::make_row_ranges(const SystemArrays &arrays)
  {
    if (!row_partition.ranges.empty())
      return;
    const int    n_rows    = dof_handler.n_dofs();
    const int    n_threads =
      problem.cells_follow_space && !uses_newton_term() ?
        std::max(1, std::min<int>(worker_threads(), n_rows / min_rows_per_thread)) :
        1;
    const double n_entries = arrays.row_start[n_rows];
    int          row       = 0;
    for (int t = 0; t < n_threads; ++t)
      {
        const int begin = row;
        while (row < n_rows && (t == n_threads - 1 ||
                                arrays.row_start[row] < n_entries * (t + 1) / n_threads))
          ++row;
        row_partition.ranges.push_back(RowRange{begin, row});
      }
  }



  template <int dim>
  void
  FlowSolver<dim>::make_row_range_cells(const SystemArrays &arrays)
  {
    auto &cells = row_partition.cells;
    if (!cells.empty())
      return;
    find_linear_cell_entry_positions(arrays);
    cells.resize(row_partition.ranges.size());
    for (unsigned int c = 0; c < linear_cells.size(); ++c)
      for (unsigned int t = 0; t < row_partition.ranges.size(); ++t)
        {
          const RowRange &rows = row_partition.ranges[t];
          const auto     &dofs = linear_cells[c].dofs;
          const auto      n_in = std::count_if(dofs.begin(), dofs.end(), [&rows](const auto i) {
            return rows.contains(i);
          });
          if (n_in > 0)
            cells[t].push_back({c, n_in == int(dofs.size())});
        }
  }



  template <int dim>
  void
  FlowSolver<dim>::for_each_cell_block(
    const std::function<void(unsigned int, unsigned int)> &job) const
  {
    const std::size_t n_cells  = linear_cells.size();
    const std::size_t n_blocks = row_partition.ranges.size();
    for_each_row_range([&](const RowRange &, const unsigned int t) {
      job(n_cells * t / n_blocks, n_cells * (t + 1) / n_blocks);
    });
  }



  // Before the threads add to the system: they use no scratch.
  template <int dim>
  void
  FlowSolver<dim>::find_linear_cell_entry_positions(const SystemArrays &arrays)
  {
    constexpr unsigned int n_dofs = LinearCell::n * (dim + 1);
    for (unsigned int c = 0; c < linear_cells.size(); ++c)
      {
        int *position = &cell_entry_positions[std::size_t(c) * n_dofs * n_dofs];
        if (position[0] != unset_position)
          continue;
        const LinearCell &cell = linear_cells[c];
        std::copy(cell.dofs.begin(), cell.dofs.end(), scratch.dof_indices.begin());
        std::array<bool, n_dofs> constrained{};
        if (cell.has_constrained_dof)
          for (unsigned int k = 0; k < n_dofs; ++k)
            constrained[k] = constraints.is_constrained(cell.dofs[k]);
        find_cell_entry_positions(cell.has_constrained_dof ? constrained.data() : nullptr,
                                  arrays,
                                  position);
      }
  }



  template <int dim>
  void
  FlowSolver<dim>::for_each_row_range(
    const std::function<void(const RowRange &, unsigned int)> &job) const
  {
    const auto &ranges = row_partition.ranges;
    if (ranges.size() == 1)
      job(ranges[0], 0);
    else
      worker_pool().run(ranges.size(), [&](const unsigned int t) { job(ranges[t], t); });
  }



  // No cell matrix: the entries go straight into the CSR values (the
  // entries that stay zero, between velocity components, are not added).
  // Wall cells are condensed from the cell matrix that
  // assemble_linear_cell(cell_index, false) would give.
  template <int dim>
  void
  FlowSolver<dim>::add_linear_cell_without_viscous_block(const unsigned int  cell_index,
                                                         const SystemArrays &arrays,
                                                         const RowRange     &rows,
                                                         const bool          inside) const
  {
    constexpr unsigned int     n         = LinearCell::n;
    constexpr unsigned int     n_dofs    = n * (dim + 1);
    const LinearCell          &cell      = linear_cells[cell_index];
    const LinearCellViscosity &viscosity = linear_cell_viscosities[cell_index];
    // Lagged: reassembles_viscous_part_only() needs it.
    const double tau         = lagged_stabilisation[cell_index];
    const double pspg_weight = tau * viscosity.measure;
    if (cell.has_constrained_dof)
      {
        std::array<double, n_dofs * n_dofs> matrix{};
        std::array<double, n_dofs>          rhs{};
        for_each_linear_element_entry(
          cell,
          tau,
          pspg_weight,
          [&matrix](const unsigned int i, const unsigned int j, const double entry) {
            matrix[i * n_dofs + j] += entry;
          },
          [&rhs](const unsigned int i, const double entry) { rhs[i] += entry; });
        add_condensed_cell(
          cell_index, cell.dofs.data(), n_dofs, matrix.data(), rhs.data(), arrays, rows);
        return;
      }

    const int *position = &cell_entry_positions[std::size_t(cell_index) * n_dofs * n_dofs];
    double    *value    = arrays.value;
    double    *rhs      = arrays.rhs;
    const auto in_rows  = [&cell, &rows, inside](const unsigned int i) {
      return inside || rows.contains(cell.dofs[i]);
    };
    for_each_linear_element_entry(
      cell,
      tau,
      pspg_weight,
      [position, value, &in_rows](const unsigned int i, const unsigned int j, const double entry) {
        if (in_rows(i))
          value[position[i * n_dofs + j]] += entry;
      },
      [&cell, rhs, &in_rows](const unsigned int i, const double entry) {
        if (in_rows(i))
          rhs[cell.dofs[i]] += entry;
      });
  }



  template <int dim>
  void
  FlowSolver<dim>::add_linear_viscous_block(const unsigned int  cell_index,
                                            const double        viscosity_integral,
                                            const SystemArrays &arrays,
                                            const RowRange     &rows,
                                            const bool          inside) const
  {
    constexpr unsigned int n      = LinearCell::n;
    constexpr unsigned int n_dofs = n * (dim + 1);
    const LinearCell      &data   = linear_cells[cell_index];
    const auto            &u      = scratch.velocity_dof;
    if (data.has_constrained_dof)
      {
        // Wall cells: condensed like the other terms, from the cell matrix
        // that add_gradient_terms() would give.
        std::array<double, n_dofs * n_dofs> matrix{};
        const std::array<double, n_dofs>    rhs{};
        if (viscosity_integral != 0.)
          for_each_viscous_entry<dim>(
            n,
            data.gradient,
            u,
            viscosity_integral,
            [&matrix](const unsigned int i, const unsigned int j, const double entry) {
              matrix[i * n_dofs + j] += entry;
            });
        add_condensed_cell(
          cell_index, data.dofs.data(), n_dofs, matrix.data(), rhs.data(), arrays, rows);
        return;
      }
    const int *position = &cell_entry_positions[std::size_t(cell_index) * n_dofs * n_dofs];
    double    *value    = arrays.value;
    if (inside)
      for_each_viscous_entry<dim>(
        n,
        data.gradient,
        u,
        viscosity_integral,
        [position, value](const unsigned int i, const unsigned int j, const double entry) {
          value[position[i * n_dofs + j]] += entry;
        });
    else
      for_each_viscous_entry<dim>(
        n,
        data.gradient,
        u,
        viscosity_integral,
        [position, value, &data, &rows](const unsigned int i,
                                        const unsigned int j,
                                        const double       entry) {
          if (rows.contains(data.dofs[i]))
            value[position[i * n_dofs + j]] += entry;
        });
  }



  // Each entry is the value that add_gradient_terms() and the element
  // terms used to accumulate into the zeroed cell matrix, so both sinks
  // below give the same sums to the bit.
  template <int dim>
  template <typename AddEntry, typename AddRhs>
  void
  FlowSolver<dim>::for_each_linear_element_entry(const LinearCell &cell,
                                                 const double      tau,
                                                 const double      pspg_weight,
                                                 AddEntry        &&add,
                                                 AddRhs          &&add_rhs) const
  {
    // Velocity and pressure share the base element.
    constexpr unsigned int n               = LinearCell::n;
    const auto            &u               = scratch.velocity_dof;
    const auto            &p               = scratch.pressure_dof;
    const auto            &G               = cell.gradient;
    const auto            &mean            = cell.mean;
    const double           inertia         = inertia_coefficient;
    const double           pspg_inertia    = pspg_inertia_coefficient();
    const double           compressibility = compressibility_coefficient;
    for (unsigned int a = 0; a < n; ++a)
      {
        for (unsigned int b = 0; b < n; ++b)
          {
            for (unsigned int c = 0; c < dim; ++c)
              {
                // rho/dt v.w; -p div w; -q div v - tau rho/dt v.grad q
                add(u[c * n + a], u[c * n + b], 0. + inertia * cell.mass[a][b]);
                add(u[c * n + a], p[b], 0. - mean[b] * G[a][c]);
                add(p[b],
                    u[c * n + a],
                    0. - (mean[b] * G[a][c] + tau * pspg_inertia * mean[a] * G[b][c]));
              }
            // -tau grad p . grad q - 1/(K dt) p q
            const double pspg = pspg_weight != 0. ? 0. - pspg_weight * (G[a] * G[b]) : 0.;
            add(p[a], p[b], pspg - compressibility * cell.mass[a][b]);
          }
        for (unsigned int c = 0; c < dim; ++c)
          add_rhs(u[c * n + a], 0. + cell.force_moment[a][c]);
        add_rhs(p[a],
                0. - (compressibility * cell.previous_pressure_moment[a] +
                      tau * (cell.pspg_force_integral * G[a]) + cell.volume_source * mean[a]));
      }
  }



  template <int dim>
  void
  FlowSolver<dim>::add_linear_element_terms(const LinearCell &cell,
                                            const double      viscosity_integral,
                                            const double      measure,
                                            const double      tau)
  {
    AssertDimension(scratch.velocity_phi.size(), LinearCell::n);
    for (unsigned int a = 0; a < LinearCell::n; ++a)
      scratch.velocity_grad[a] = scratch.pressure_grad[a] = cell.gradient[a];
    add_gradient_terms(viscosity_integral, 0.);
    FullMatrix<double> &matrix = scratch.matrix;
    Vector<double>     &rhs    = scratch.rhs;
    for_each_linear_element_entry(
      cell,
      tau,
      tau * measure,
      [&matrix](const unsigned int i, const unsigned int j, const double entry) {
        matrix(i, j) += entry;
      },
      [&rhs](const unsigned int i, const double value) { rhs(i) += value; });
  }



  template <int dim>
  void
  FlowSolver<dim>::assemble_system()
  {
    // Assembly by parts sets every value itself.
    if (!reassembles_viscous_part_only())
      {
        system_matrix = 0.;
        system_rhs    = 0.;
      }

    const SystemArrays arrays = system_arrays();
    make_row_ranges(arrays);
    if (velocity_degree(parameters.discretisation) == 1)
      {
        if (first_iteration)
          compute_linear_cells();
        make_row_range_cells(arrays);
        compute_linear_cell_viscosities();
        if (reassembles_viscous_part_only())
          assemble_linear_system_by_parts(arrays);
        else
          for (unsigned int c = 0; c < linear_cells.size(); ++c)
            {
              const LinearCellViscosity viscosity = assemble_linear_cell(c);
              add_cell_to_system(c, linear_cells[c].has_constrained_dof, arrays);
              if (uses_newton_term())
                add_linear_tangent_block(c, viscosity, arrays);
            }
        system_matrix.compress(VectorOperation::add);
        system_rhs.compress(VectorOperation::add);
        return;
      }

    const bool need_iterate = !rheology.is_linear();
    const bool need_previous =
      inertia_coefficient != 0. || compressibility_coefficient != 0.;
    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        fe_values->reinit(cell);
        cell->get_dof_indices(scratch.dof_indices);
        for (unsigned int i = 0; i < scratch.dof_indices.size(); ++i)
          {
            if (need_iterate)
              scratch.local_solution[i] =
                current_values[scratch.dof_indices[i]];
            if (need_previous)
              scratch.local_previous_solution[i] =
                previous_values[scratch.dof_indices[i]];
          }
        assemble_cell_system(cell);
        const bool has_constrained_dof =
          std::any_of(scratch.dof_indices.begin(),
                      scratch.dof_indices.end(),
                      [this](const auto i) { return constraints.is_constrained(i); });
        add_cell_to_system(cell->active_cell_index(), has_constrained_dof, arrays);
      }
    system_matrix.compress(VectorOperation::add);
    system_rhs.compress(VectorOperation::add);
  }



  template <int dim>
  typename FlowSolver<dim>::SystemArrays
  FlowSolver<dim>::system_arrays()
  {
    Epetra_CrsMatrix &matrix = writable_epetra_matrix(system_matrix);
    SystemArrays      arrays;
    const bool        contiguous =
      matrix.StorageOptimized() &&
      matrix.ExtractCrsDataPointers(arrays.row_start, arrays.column, arrays.value) == 0;
    AssertThrow(contiguous, ExcMessage("the Epetra matrix is not in optimised storage"));
    arrays.rhs = system_rhs.trilinos_vector()[0];
    if (!rows_sorted)
      {
        rows_sorted = true;
        for (int r = 0; r < matrix.NumMyRows() && *rows_sorted; ++r)
          for (int k = arrays.row_start[r] + 1; k < arrays.row_start[r + 1]; ++k)
            if (arrays.column[k - 1] >= arrays.column[k])
              rows_sorted = false;
      }
    arrays.sorted = *rows_sorted;
    // Serial: the local index of every row, column and vector entry is its
    // DoF index.
    const auto identity = [this](const Epetra_BlockMap &map) {
      return map.LinearMap() && map.MinMyGID() == 0 &&
             map.NumMyElements() == static_cast<int>(dof_handler.n_dofs());
    };
    AssertThrow(identity(matrix.RowMap()) && identity(matrix.ColMap()) &&
                  identity(system_rhs.trilinos_vector().Map()),
                ExcMessage("the system is not serial"));
    return arrays;
  }



  template <int dim>
  void
  FlowSolver<dim>::add_cell_to_system(const unsigned int  cell_index,
                                      const bool          has_constrained_dof,
                                      const SystemArrays &arrays)
  {
    const std::vector<types::global_dof_index> &dofs = scratch.dof_indices;
    const int n        = dofs.size();
    int      *position = &cell_entry_positions[std::size_t(cell_index) * n * n];

    if (!has_constrained_dof)
      {
        // Most cells: add the cell matrix straight into the CSR values.
        if (position[0] == unset_position)
          find_cell_entry_positions(nullptr, arrays, position);
        for (int k = 0; k < n * n; ++k)
          arrays.value[position[k]] += (&scratch.matrix(0, 0))[k];
        for (int i = 0; i < n; ++i)
          arrays.rhs[dofs[i]] += scratch.rhs(i);
        return;
      }

    if (position[0] == unset_position)
      {
        std::array<bool, max_dofs_per_cell> constrained;
        for (int k = 0; k < n; ++k)
          constrained[k] = constraints.is_constrained(dofs[k]);
        find_cell_entry_positions(constrained.data(), arrays, position);
      }
    add_condensed_cell(cell_index,
                       dofs.data(),
                       n,
                       &scratch.matrix(0, 0),
                       scratch.rhs.begin(),
                       arrays,
                       RowRange{0, int(dof_handler.n_dofs())});
  }



  // A cell with a wall DoF, condensed as AffineConstraints::
  // distribute_local_to_global() does for Dirichlet lines (and gives the
  // same values): unconstrained rows lose the constrained columns, whose
  // known values g_j move to the right-hand side; a constrained row keeps
  // only |A_ii| (the mean |A_kk| of the cell if that is zero) on its
  // diagonal and nothing on the right-hand side.
  template <int dim>
  void
  FlowSolver<dim>::add_condensed_cell(const unsigned int             cell_index,
                                      const types::global_dof_index *dofs,
                                      const int                      n,
                                      const double                  *matrix,
                                      const double                  *cell_rhs,
                                      const SystemArrays            &arrays,
                                      const RowRange                &rows) const
  {
    const int *position = &cell_entry_positions[std::size_t(cell_index) * n * n];
    Assert(position[0] != unset_position, ExcInternalError());
    std::array<bool, max_dofs_per_cell>   constrained{};
    std::array<double, max_dofs_per_cell> known_value; // nonzero g_j only
    std::array<int, max_dofs_per_cell>    inhomogeneous;
    int                                   n_inhomogeneous = 0;
    double                                mean_diagonal   = 0.;
    for (int k = 0; k < n; ++k)
      {
        constrained[k] = constraints.is_constrained(dofs[k]);
        if (constrained[k] && constraints.is_inhomogeneously_constrained(dofs[k]))
          {
            inhomogeneous[n_inhomogeneous++] = k;
            known_value[k]                   = constraints.get_inhomogeneity(dofs[k]);
          }
        mean_diagonal += std::abs(matrix[k * n + k]);
      }
    mean_diagonal /= n;
    for (int i = 0; i < n; ++i)
      {
        if (!rows.contains(dofs[i]))
          continue;
        if (constrained[i])
          {
            const double d = std::abs(matrix[i * n + i]);
            arrays.value[position[i * n + i]] += (d != 0. ? d : mean_diagonal);
            continue;
          }
        for (int j = 0; j < n; ++j)
          if (position[i * n + j] != absent_position)
            arrays.value[position[i * n + j]] += matrix[i * n + j];
        double rhs = cell_rhs[i];
        for (int k = 0; k < n_inhomogeneous; ++k)
          rhs -= matrix[i * n + inhomogeneous[k]] * known_value[inhomogeneous[k]];
        if (rhs != 0.)
          arrays.rhs[dofs[i]] += rhs;
      }
  }



  template <int dim>
  void
  FlowSolver<dim>::find_cell_entry_positions(const bool         *constrained,
                                             const SystemArrays &arrays,
                                             int                *position) const
  {
    const std::vector<types::global_dof_index> &dofs = scratch.dof_indices;
    const int n = dofs.size();
    // The cell's columns in ascending order: in a sorted row, one forward
    // sweep then finds them all.
    std::array<int, max_dofs_per_cell> by_column;
    std::iota(by_column.begin(), by_column.begin() + n, 0);
    std::sort(by_column.begin(), by_column.begin() + n, [&dofs](const int a, const int b) {
      return dofs[a] < dofs[b];
    });
    for (int i = 0; i < n; ++i)
      {
        if (copy_positions_of_equal_row(i, constrained, arrays, position))
          continue;
        const int *entry = arrays.column + arrays.row_start[dofs[i]];
        const int *end   = arrays.column + arrays.row_start[dofs[i] + 1];
        for (int k = 0; k < n; ++k)
          {
            const int  j = by_column[k];
            const bool kept =
              constrained == nullptr || i == j || !(constrained[i] || constrained[j]);
            if (!kept)
              {
                position[i * n + j] = absent_position;
                continue;
              }
            const int col = dofs[j];
            if (arrays.sorted)
              while (entry != end && *entry < col)
                ++entry;
            else
              entry = arrays.find(dofs[i], col);
            AssertThrow(entry != nullptr && entry != end && *entry == col,
                        ExcMessage("cell entry missing from the sparsity pattern"));
            position[i * n + j] = entry - arrays.column;
          }
      }
  }



  // A free row of the cell whose columns are those of an earlier free row
  // of the cell (another DoF of the same node) has its entries at the same
  // offsets from its row start.
  template <int dim>
  bool
  FlowSolver<dim>::copy_positions_of_equal_row(const int           i,
                                               const bool         *constrained,
                                               const SystemArrays &arrays,
                                               int                *position) const
  {
    const std::vector<types::global_dof_index> &dofs = scratch.dof_indices;
    const int                                   n    = dofs.size();
    const auto free = [&](const int k) { return constrained == nullptr || !constrained[k]; };
    if (first_equal_row.empty() || !arrays.sorted || !free(i))
      return false;
    for (int earlier = 0; earlier < i; ++earlier)
      if (free(earlier) && first_equal_row[dofs[earlier]] == first_equal_row[dofs[i]])
        {
          const int shift = arrays.row_start[dofs[i]] - arrays.row_start[dofs[earlier]];
          for (int j = 0; j < n; ++j)
            position[i * n + j] = position[earlier * n + j] == absent_position ?
                                    absent_position :
                                    position[earlier * n + j] + shift;
          return true;
        }
    return false;
  }



  template <int dim>
  bool
  FlowSolver<dim>::equilibrate_system(const bool recompute_scaling)
  {
    // Symmetric scaling D A D y = D b, x = D y. Velocity rows by their
    // diagonal; pressure rows by the diagonal of the approximate Schur
    // complement C + B diag(A)^-1 B^T, which is nonzero for Taylor-Hood too.
    // Without it KLU pivots off the diagonal and fills in badly (20-40x
    // slower) or loses accuracy, for mu = 1e9 or rho/dt = 1e6.
    const SystemArrays arrays  = system_arrays(); // local index = DoF index
    Epetra_Vector     &scaling = *dof_scaling.trilinos_vector()(0);
    const int          n       = is_velocity_dof.size();
    make_row_ranges(arrays);
    if (recompute_scaling)
      {
        if (diagonal_positions.empty())
          {
            diagonal_positions.resize(n);
            for (int row = 0; row < n; ++row)
              {
                const int *entry        = arrays.find(row, row);
                diagonal_positions[row] = entry ? entry - arrays.column : absent_position;
              }
          }
        // |A_ii| of each row, and of the velocity rows only (0 on pressure
        // rows) for the Schur complement's B diag(A)^-1 B^T.
        std::vector<double> &diagonal          = equilibration_diagonal;
        std::vector<double> &velocity_diagonal = equilibration_velocity_diagonal;
        diagonal.resize(n);
        velocity_diagonal.resize(n);
        for_each_row_range([&](const RowRange &rows, unsigned int) {
          for (int row = rows.begin; row < rows.end; ++row)
            {
              const int position     = diagonal_positions[row];
              diagonal[row]          = position != absent_position ?
                                         std::abs(arrays.value[position]) :
                                         0.;
              velocity_diagonal[row] = is_velocity_dof[row] ? diagonal[row] : 0.;
            }
        });
        for_each_row_range([&](const RowRange &rows, unsigned int) {
          for (int row = rows.begin; row < rows.end; ++row)
            {
              double weight = diagonal[row];
              if (!is_velocity_dof[row])
                for (int k = arrays.row_start[row]; k < arrays.row_start[row + 1]; ++k)
                  {
                    const double d = velocity_diagonal[arrays.column[k]];
                    if (d != 0.)
                      weight += arrays.value[k] * arrays.value[k] / d;
                  }
              scaling[row] = weight > 0. ? 1. / std::sqrt(weight) : 1.;
            }
        });
      }

    // A NaN or infinite entry stays so after the scaling (its row's or
    // column's scaling becomes NaN, 1 or 0, and inf times 0 is NaN), and a
    // finite system has a positive, finite scaling: this pass also checks
    // that the assembled system is finite.
    std::vector<char> finite(row_partition.ranges.size(), true);
    const double     *scale = &scaling[0];
    for_each_row_range([&](const RowRange &rows, const unsigned int t) {
      bool rows_finite = true;
      for (int row = rows.begin; row < rows.end; ++row)
        {
          const double row_scale = scale[row];
          for (int k = arrays.row_start[row]; k < arrays.row_start[row + 1]; ++k)
            {
              arrays.value[k] = arrays.value[k] * row_scale * scale[arrays.column[k]];
              rows_finite &= std::isfinite(arrays.value[k]);
            }
          arrays.rhs[row] *= row_scale;
          rows_finite &= std::isfinite(arrays.rhs[row]);
        }
      finite[t] = rows_finite;
    });
    return std::all_of(finite.begin(), finite.end(), [](const char f) { return f; });
  }



  namespace
  {
    bool
    rows_are_sorted(const int n, const int *row_start, const int *column)
    {
      for (int r = 0; r < n; ++r)
        for (int k = row_start[r] + 1; k < row_start[r + 1]; ++k)
          if (column[k - 1] >= column[k])
            return false;
      return true;
    }

    template <typename Storage>
    void
    copy_sorted_rows(const Epetra_CrsMatrix &matrix, Storage &e)
    {
      e.row_start.assign(1, 0);
      e.column.clear();
      e.value.clear();
      std::vector<std::pair<int, double>> row;
      for (int r = 0; r < matrix.NumMyRows(); ++r)
        {
          int     length;
          double *values;
          int    *indices;
          matrix.ExtractMyRowView(r, length, values, indices);
          row.resize(length);
          for (int k = 0; k < length; ++k)
            row[k] = {indices[k], values[k]};
          std::sort(row.begin(), row.end());
          for (const auto &[c, v] : row)
            {
              e.column.push_back(c);
              e.value.push_back(v);
            }
          e.row_start.push_back(e.column.size());
        }
    }
  } // namespace



  // Eigen's sparse direct solvers and the supernodal LDLT, on the (serial)
  // Epetra matrix in compressed rows. The symbolic analysis is kept across
  // the Picard iterations of a mesh.
  template <int dim>
  struct FlowSolver<dim>::EigenSolvers
  {
    using ColumnMatrix = Eigen::SparseMatrix<double, Eigen::ColMajor, int>;
    using RowMatrix    = Eigen::SparseMatrix<double, Eigen::RowMajor, int>;

    Eigen::SimplicialLDLT<ColumnMatrix, Eigen::Lower, Eigen::AMDOrdering<int>> ldlt;
    SparseLDLT                                                                 supernodal;
    SparseLDLTSingle                                                           supernodal_single;
    Eigen::SparseLU<ColumnMatrix, Eigen::COLAMDOrdering<int>>                  lu;
    bool pattern_analyzed = false; ///< the symbolic analysis of this mesh is done
    bool single_analyzed  = false; ///< the same, of the single-precision factor
    bool factorised       = false; ///< an LDLT factor of this mesh is held
    bool single_failed    = false; ///< the float factor failed on this mesh
    /// Meshes on which the single-precision factor was replaced by the double one.
    unsigned long single_precision_fallbacks = 0;

    /// A new mesh: every symbolic analysis is redone, the float factor tried again.
    void
    forget_pattern()
    {
      pattern_analyzed = false;
      single_analyzed  = false;
      single_failed    = false;
    }

    /// A matrix in compressed rows, sorted by column (serial: local indices
    /// are global indices).
    struct Rows
    {
      int     n;
      int    *row_start;
      int    *column;
      double *value;
    };

    /// Epetra's own arrays when its storage is contiguous and sorted, as
    /// after FillComplete(); else a sorted copy kept here. known_sorted
    /// skips the check of the order (FlowSolver keeps it per mesh).
    Rows
    rows_of(const Epetra_CrsMatrix &matrix, const bool known_sorted)
    {
      Rows rows{matrix.NumMyRows(), nullptr, nullptr, nullptr};
      if (!(matrix.StorageOptimized() &&
            matrix.ExtractCrsDataPointers(rows.row_start, rows.column, rows.value) == 0 &&
            (known_sorted || rows_are_sorted(rows.n, rows.row_start, rows.column))))
        {
          copy_sorted_rows(matrix, *this);
          rows.row_start = row_start.data();
          rows.column    = column.data();
          rows.value     = value.data();
        }
      return rows;
    }

    /// A symmetric matrix's compressed rows, read as its compressed columns.
    static Eigen::Map<const ColumnMatrix>
    symmetric_columns(const Rows &rows)
    {
      return {rows.n, rows.n, rows.row_start[rows.n], rows.row_start, rows.column, rows.value};
    }

    /// Factorises with one of Eigen's sparse solvers, analysing the pattern
    /// first on a new mesh; false if the factorisation failed.
    template <typename Solver, typename Matrix>
    bool
    factorize_with(Solver &solver, const Matrix &matrix)
    {
      if (!pattern_analyzed)
        {
          solver.analyzePattern(matrix);
          pattern_analyzed = true;
        }
      solver.factorize(matrix);
      return solver.info() == Eigen::Success;
    }

    /// LDLT of a symmetric matrix, analysing the pattern first on a new mesh.
    void
    factorize_symmetric(const Rows &rows, const DirectSolverPackage package)
    {
      if (package == DirectSolverPackage::supernodal_ldlt)
        factorize_supernodal(supernodal, pattern_analyzed, rows);
      else if (package == DirectSolverPackage::supernodal_ldlt_single)
        factorize_supernodal(supernodal_single, single_analyzed, rows);
      else if (!factorize_with(ldlt, symmetric_columns(rows)))
        throw NumericalFailure("Eigen LDLT factorisation failed (matrix not "
                               "quasi-definite?)");
      factorised = true;
    }

    template <typename Factor>
    static void
    factorize_supernodal(Factor &factor, bool &analyzed, const Rows &rows)
    {
      if (!analyzed)
        {
          factor.threads = worker_threads();
          factor.analyze(rows.n, rows.row_start, rows.column);
          analyzed = true;
        }
      try
        {
          factor.factorize(rows.value);
        }
      catch (const std::runtime_error &failure)
        {
          throw NumericalFailure(std::string("Supernodal LDLT: ") + failure.what());
        }
    }

    /// A^-1 r with the LDLT factor of factorize_symmetric().
    Eigen::VectorXd
    apply_inverse(const Eigen::VectorXd &r, const DirectSolverPackage package) const
    {
      if (package == DirectSolverPackage::eigen_ldlt)
        return ldlt.solve(r);
      Eigen::VectorXd y(r.size());
      if (package == DirectSolverPackage::supernodal_ldlt)
        supernodal.solve(r.data(), y.data());
      else
        supernodal_single.solve(r.data(), y.data());
      return y;
    }

    /// x = A^-1 b by sparse LU, for unsymmetric matrices.
    void
    solve_unsymmetric(const Rows &rows, const double *b, double *x)
    {
      const ColumnMatrix columns = Eigen::Map<const RowMatrix>(
        rows.n, rows.n, rows.row_start[rows.n], rows.row_start, rows.column, rows.value);
      if (!factorize_with(lu, columns))
        throw NumericalFailure("Eigen SparseLU factorisation failed: " + lu.lastErrorMessage());
      const Eigen::Map<const Eigen::VectorXd> rhs(b, rows.n);
      Eigen::Map<Eigen::VectorXd>(x, rows.n) = lu.solve(rhs);
    }

    std::vector<int>    row_start, column;
    std::vector<double> value;
  };



  template <int dim>
  FlowSolver<dim>::~FlowSolver() = default;



  namespace
  {
    /**
     * Right-preconditioned BiCGSTAB for A x = b, from the initial x, with
     * the preconditioner apply_inverse(r) ~ A^-1 r. Returns the number of
     * iterations, or 0 if the relative residual did not reach `tolerance`
     * within max_iterations (x is then unusable).
     */
    template <typename Matrix, typename Preconditioner>
    unsigned int
    preconditioned_bicgstab(const Matrix          &A,
                            const Eigen::VectorXd &b,
                            Eigen::VectorXd       &x,
                            const Preconditioner  &apply_inverse,
                            const double           tolerance,
                            const unsigned int     max_iterations)
    {
      const double    target = tolerance * b.norm();
      Eigen::VectorXd r      = b - A * x;
      if (r.norm() <= target)
        return 1;
      const Eigen::VectorXd r0 = r;
      Eigen::VectorXd       p  = Eigen::VectorXd::Zero(b.size());
      Eigen::VectorXd       v  = p;
      double                rho = 1., alpha = 1., omega = 1.;
      for (unsigned int k = 1; k <= max_iterations; ++k)
        {
          const double rho_new = r0.dot(r);
          if (rho_new == 0. || omega == 0.)
            return 0;
          p = r + (rho_new / rho) * (alpha / omega) * (p - omega * v);
          const Eigen::VectorXd y = apply_inverse(p);
          v                       = A * y;
          alpha                   = rho_new / r0.dot(v);
          x += alpha * y;
          r -= alpha * v;
          if (r.norm() <= target)
            return k;
          const Eigen::VectorXd z = apply_inverse(r);
          const Eigen::VectorXd t = A * z;
          omega                   = t.dot(r) / t.dot(t);
          x += omega * z;
          r -= omega * t;
          if (!std::isfinite(r.norm()))
            return 0;
          if (r.norm() <= target)
            return k;
          rho = rho_new;
        }
      return 0;
    }


    /// A later Picard iteration on the same mesh: BiCGSTAB on the matrix
    /// `columns`, preconditioned by the factor of an earlier matrix (same
    /// scaling), started from the last solution x / dof_scaling. Returns
    /// its iterations (x then holds the solution), or 0 if it did not
    /// converge (x unchanged).
    template <typename Matrix, typename Inverse>
    unsigned int
    solve_with_earlier_factor(const Matrix                           &columns,
                              const Eigen::Map<const Eigen::VectorXd> &b,
                              Eigen::Map<Eigen::VectorXd>             &x,
                              const Epetra_Vector                     &dof_scaling,
                              const Inverse                           &apply_inverse,
                              const double                             tolerance)
    {
      Eigen::VectorXd y(x.size());
      for (int i = 0; i < x.size(); ++i)
        y[i] = x[i] / dof_scaling[i];
      const unsigned int iterations = preconditioned_bicgstab(columns,
                                                              Eigen::VectorXd(b),
                                                              y,
                                                              apply_inverse,
                                                              tolerance,
                                                              /*max_iterations=*/20);
      if (iterations > 0)
        x = y;
      return iterations;
    }


    /// Without pivoting, the factorisation of a badly conditioned
    /// quasi-definite system can lose accuracy: check the direct solution
    /// x of A x = b, and refine it. Returns the refinement steps; throws a
    /// NumericalFailure if the backward error stays too large.
    template <typename Rows, typename Inverse>
    unsigned int
    refine_direct_solution(const Rows                   &rows,
                           const double                 *b,
                           double                       *x,
                           const Inverse                &apply_inverse,
                           const Parameters::FlowSolver &parameters)
    {
      const int  n       = rows.n;
      const auto inverse = [&](const double *r, double *dx) {
        Eigen::Map<Eigen::VectorXd>(dx, n) = apply_inverse(Eigen::Map<const Eigen::VectorXd>(r, n));
      };
      const Refinement refinement = refine_solution(n,
                                                    rows.row_start,
                                                    rows.column,
                                                    rows.value,
                                                    b,
                                                    x,
                                                    inverse,
                                                    parameters.direct_backward_error,
                                                    parameters.max_refinement_steps);
      if (refinement.backward_error > parameters.direct_backward_error)
        {
          std::ostringstream text;
          text << package_name(parameters.direct_solver_package) << ": backward error "
               << refinement.backward_error << " after " << refinement.steps
               << " refinement steps, above Flow solver/Direct "
               << "backward error = " << parameters.direct_backward_error
               << " (the system is too badly conditioned for a factorisation without "
                  "pivoting: use Amesos_Klu or Eigen_SparseLU)";
          throw NumericalFailure(text.str());
        }
      return refinement.steps;
    }
  } // namespace



  template <int dim>
  unsigned int
  FlowSolver<dim>::solve_with_eigen(const bool reuse_factor)
  {
    if (!eigen)
      {
        eigen = std::make_unique<EigenSolvers>();
        eigen->supernodal_single.wide_vector_kernels  = parameters.wide_vector_kernels;
        eigen->supernodal_single.short_vector_kernels = parameters.short_vector_kernels;
      }
    EigenSolvers                     &e    = *eigen;
    // The assembly has found the order of the rows (system_arrays()).
    const typename EigenSolvers::Rows rows =
      e.rows_of(system_matrix.trilinos_matrix(), rows_sorted.value_or(false));
    const int                         n    = rows.n;

    const Eigen::Map<const Eigen::VectorXd> b(system_rhs.trilinos_vector()[0], n);
    Eigen::Map<Eigen::VectorXd>             x(solution.trilinos_vector()[0], n);

    if (!parameters.symmetric_package())
      {
        e.solve_unsymmetric(rows, b.data(), x.data());
        return 0;
      }

    // A single-precision factor that fails (a pivot out of float's range)
    // or whose solution does not refine to the backward error is replaced
    // by the double-precision one, for the rest of the mesh.
    constexpr DirectSolverPackage double_factor = DirectSolverPackage::supernodal_ldlt;
    const DirectSolverPackage     package = factor_package();
    const auto apply_inverse = [&](const Eigen::VectorXd &r) {
      return e.apply_inverse(r, package);
    };

    if (reuse_factor && e.factorised)
      if (const unsigned int iterations =
            solve_with_earlier_factor(EigenSolvers::symmetric_columns(rows),
                                      b,
                                      x,
                                      *dof_scaling.trilinos_vector()(0),
                                      apply_inverse,
                                      parameters.linear_tolerance);
          iterations > 0)
        return iterations;

    const auto factorize_and_solve = [&](const DirectSolverPackage factor) {
      const auto inverse = [&](const Eigen::VectorXd &r) { return e.apply_inverse(r, factor); };
      e.factorize_symmetric(rows, factor);
      x = inverse(b);
      return refine_direct_solution(rows, b.data(), x.data(), inverse, parameters);
    };
    if (package != DirectSolverPackage::supernodal_ldlt_single)
      return factorize_and_solve(package);
    try
      {
        return factorize_and_solve(package);
      }
    catch (const NumericalFailure &)
      {
        e.single_failed = true;
        ++e.single_precision_fallbacks;
        return parameters.max_refinement_steps + factorize_and_solve(double_factor);
      }
  }



  template <int dim>
  DirectSolverPackage
  FlowSolver<dim>::factor_package() const
  {
    return parameters.direct_solver_package == DirectSolverPackage::supernodal_ldlt_single &&
               eigen && eigen->single_failed ?
             DirectSolverPackage::supernodal_ldlt :
             parameters.direct_solver_package;
  }



  template <int dim>
  unsigned long
  FlowSolver<dim>::single_precision_fallbacks() const
  {
    return eigen ? eigen->single_precision_fallbacks : 0;
  }



  template <int dim>
  unsigned int
  FlowSolver<dim>::solve_linear_system()
  {
    // Reusing an LDLT factor needs the scaling it was computed with.
    const bool reuse_factor = parameters.reuse_factorisation &&
                              parameters.linear_solver == LinearSolverKind::direct &&
                              parameters.symmetric_package() &&
                              eigen && eigen->factorised;
    if (!equilibrate_system(/*recompute_scaling=*/!reuse_factor))
      throw NonFiniteSystem();

    unsigned int iterations = 0;
    if (parameters.linear_solver == LinearSolverKind::direct && !parameters.amesos_package())
      iterations = solve_with_eigen(reuse_factor);
    else if (parameters.linear_solver == LinearSolverKind::direct)
      {
        SolverControl                  control(1,
                              0.,
                              /*log_history=*/false,
                              /*log_result=*/false);
        TrilinosWrappers::SolverDirect solver(
          control,
          TrilinosWrappers::SolverDirect::AdditionalData(
            false, package_name(parameters.direct_solver_package)));
        solver.solve(system_matrix, solution, system_rhs);
      }
    else
      {
        // Start from the last iterate, in the scaled unknowns y = D^-1 x.
        Epetra_MultiVector &x = solution.trilinos_vector();
        x.ReciprocalMultiply(1., *dof_scaling.trilinos_vector()(0), x, 0.);
        if (parameters.linear_solver == LinearSolverKind::block_amg)
          {
            BlockAMGSolver::Settings settings;
            settings.relative_tolerance = parameters.linear_tolerance;
            settings.reduction          = parameters.linear_reduction;
            settings.max_iterations     = parameters.max_linear_iterations;
            const SystemArrays arrays   = system_arrays();
            iterations = block_amg.solve(
              arrays.row_start, arrays.column, arrays.value, arrays.rhs, x[0], settings);
          }
        else
          {
            SolverControl control(parameters.max_linear_iterations,
                                  parameters.linear_tolerance * system_rhs.l2_norm(),
                                  /*log_history=*/false,
                                  /*log_result=*/false);
            TrilinosWrappers::PreconditionILU preconditioner;
            preconditioner.initialize(
              system_matrix,
              TrilinosWrappers::PreconditionILU::AdditionalData(parameters.ilu_fill));
            TrilinosWrappers::SolverGMRES solver(control);
            solver.solve(system_matrix, solution, system_rhs, preconditioner);
            iterations = control.last_step();
          }
      }
    solution.scale(dof_scaling);
    constraints.distribute(solution);
    return iterations;
  }



  template <int dim>
  typename FlowSolver<dim>::VelocitySums
  FlowSolver<dim>::velocity_sums(const Vector<double> &a, const Vector<double> &b) const
  {
    VelocitySums sums;
    for (unsigned int i = 0; i < a.size(); ++i)
      if (is_velocity_dof[i])
        {
          const double difference = a[i] - b[i];
          sums.difference_squared += difference * difference;
          sums.norm_squared += a[i] * a[i];
          ++sums.n_velocity;
        }
    return sums;
  }



  template <int dim>
  double
  FlowSolver<dim>::relative_velocity_change(
    const Vector<double> &old_values,
    const Vector<double> &new_values) const
  {
    const VelocitySums sums = velocity_sums(new_values, old_values);
    if (sums.difference_squared == 0.)
      return 0.;
    // The floor: n times the squared velocity scale (an RMS velocity).
    const double scale = parameters.nonlinear_velocity_scale;
    return std::sqrt(sums.difference_squared /
                     std::max(sums.norm_squared, sums.n_velocity * scale * scale));
  }



  template <int dim>
  double
  FlowSolver<dim>::rms_velocity(const Vector<double> &values) const
  {
    const VelocitySums sums = velocity_sums(values, values);
    return sums.n_velocity > 0 ? std::sqrt(sums.norm_squared / sums.n_velocity) : 0.;
  }



  template <int dim>
  std::optional<TimerOutput::Scope>
  FlowSolver<dim>::timer_scope(const std::string &section)
  {
    std::optional<TimerOutput::Scope> scope;
    if (timer != nullptr)
      scope.emplace(*timer, section);
    return scope;
  }



  template <int dim>
  void
  FlowSolver<dim>::set_accumulated_strain(const std::vector<double> &vertex_strain)
  {
    const Triangulation<dim> &triangulation = dof_handler.get_triangulation();
    cell_accumulated_strain.assign(triangulation.n_active_cells(), 0.);
    for (const auto &cell : triangulation.active_cell_iterators())
      {
        double sum = 0.;
        for (const unsigned int v : cell->vertex_indices())
          sum += vertex_strain[cell->vertex_index(v)];
        cell_accumulated_strain[cell->active_cell_index()] = sum / cell->n_vertices();
      }
  }



  template <int dim>
  Vector<double>
  FlowSolver<dim>::chord_iterate()
  {
    const SystemArrays   arrays  = system_arrays();
    const Epetra_Vector &scaling = *dof_scaling.trilinos_vector()(0);
    const int            n       = is_velocity_dof.size();
    Eigen::VectorXd      scaled_residual(n);
    for (int row = 0; row < n; ++row)
      {
        double residual = arrays.rhs[row];
        for (int k = arrays.row_start[row]; k < arrays.row_start[row + 1]; ++k)
          residual -= arrays.value[k] * current_values[arrays.column[k]];
        scaled_residual[row] = scaling[row] * residual;
      }
    const Eigen::VectorXd scaled_update = eigen->apply_inverse(scaled_residual, factor_package());
    Vector<double>        chord         = current_values;
    for (int i = 0; i < n; ++i)
      chord[i] += scaling[i] * scaled_update[i];
    constraints.distribute(chord);
    return chord;
  }



  // Flow solver/Chord stopping test. A chord step costs about a seventh of a
  // factorisation and solve on the mesh-study column. It starts at the third
  // iteration: the factor of the first is that of the viscosity of the last
  // step, and with Anderson across steps chord steps from it passed the test
  // up to 20 times the tolerance away from the Picard solution they stood
  // for; from the third on, within 0.9 times it (3 with pairs across steps;
  // doc/benchmark_notes.md).
  template <int dim>
  bool
  FlowSolver<dim>::accept_chord_step(const unsigned int k, const double previous_change)
  {
    if (!parameters.chord_stopping_test || k < 3 || !eigen || !eigen->factorised)
      return false;
    const auto           scope = timer_scope("3c linear solve");
    const Vector<double> chord = chord_iterate();
    if (!std::isfinite(chord.l2_norm()) ||
        !picard_converged(previous_change, relative_velocity_change(current_values, chord)))
      return false;
    solution = chord;
    return true;
  }



  template <int dim>
  std::string
  FlowSolver<dim>::assemble_and_solve(const unsigned int k,
                                      const double       previous_change,
                                      FlowSolveReport   &report)
  {
    first_iteration = k == 1;
    try
      {
        const auto scope = timer_scope("3b assembly");
        assemble_system();
      }
    catch (const NumericalFailure &failure)
      {
        return failure.what() + std::string(" (Picard iteration ") +
               std::to_string(k) + ")";
      }
    report.ended_on_chord = accept_chord_step(k, previous_change);
    if (report.ended_on_chord)
      return "";
    try
      {
        const auto scope = timer_scope("3c linear solve");
        report.linear_iterations += solve_linear_system();
      }
    catch (const NonFiniteSystem &failure)
      {
        return failure.what() + std::string(" (viscosity or data; Picard iteration ") +
               std::to_string(k) + ")";
      }
    catch (const SolverControl::NoConvergence &failure)
      {
        return "linear solver did not converge in " +
               std::to_string(failure.last_step) + " iterations (residual " +
               std::to_string(failure.last_residual) + ")";
      }
    catch (const std::exception &failure)
      {
        return "linear solve failed: " + describe(failure);
      }
    if (!std::isfinite(solution.l2_norm()))
      return "the solution contains NaN or infinite values (Picard iteration " +
             std::to_string(k) + ")";
    return "";
  }



  // An iteration that contracts by q per step is q/(1 - q) times its last
  // change from its limit; q is taken from the last two changes.
  template <int dim>
  bool
  FlowSolver<dim>::picard_converged(const double previous_change, const double change) const
  {
    const double tolerance = parameters.nonlinear_tolerance;
    if (change <= tolerance)
      return true;
    if (!parameters.nonlinear_error_estimate || !(change < previous_change))
      return false;
    const double q = change / previous_change;
    return q / (1. - q) * change <= tolerance;
  }



  template <int dim>
  FlowSolveReport
  FlowSolver<dim>::solve()
  {
    FlowSolveReport    report;
    const unsigned int max_iterations =
      rheology.is_linear() ? 1 :
                             std::max(1u, parameters.max_nonlinear_iterations);
    Vector<double> old_values;
    double         previous_change = 0.;
    std::optional<AndersonAcceleration> local_anderson;
    AndersonAcceleration *anderson = start_anderson(local_anderson);
    // Pairs from earlier steps act on the first Picard solution; if the
    // iterate they give changes more than that solution did, the iteration
    // goes back to it.
    bool           pairs_carried = anderson && anderson->has_pairs();
    Vector<double> first_picard_solution;

    for (unsigned int k = 1; k <= max_iterations; ++k)
      {
        report.nonlinear_iterations = k;
        report.failure              = assemble_and_solve(k, previous_change, report);
        if (!report.failure.empty())
          {
            step_anderson.reset();
            return report;
          }

        old_values     = current_values;
        current_values = solution;
        report.relative_change =
          relative_velocity_change(old_values, current_values);
        if (rheology.is_linear() ||
            picard_converged(previous_change, report.relative_change))
          {
            report.converged = true;
            return report;
          }
        if (pairs_carried && k == 1)
          first_picard_solution = current_values;
        if (pairs_carried && k == 2)
          {
            pairs_carried = false;
            if (report.relative_change > previous_change)
              {
                anderson->forget_pairs();
                anderson->forget_last_iterate();
                current_values      = first_picard_solution;
                carry_backoff       = std::min(64u, std::max(1u, 2 * carry_backoff));
                steps_without_pairs = carry_backoff;
                ++carry_fallbacks;
                continue;
              }
            carry_backoff = 0;
          }
        previous_change = report.relative_change;
        // No extrapolation after the last iteration: no solve would use it.
        if (anderson && k < max_iterations)
          current_values = anderson->next_iterate(old_values, current_values);
      }

    // At the limit, current_values is the last solve, the iterate the last
    // test measured: the step's solution if the parameters accept it, else
    // the failure message gives its RMS velocity.
    if (parameters.accept_at_iteration_limit)
      {
        report.converged          = true;
        report.at_iteration_limit = true;
        return report;
      }
    std::ostringstream text;
    text << (anderson ? "Anderson-accelerated " : "")
         << "Picard iteration did not converge in " << max_iterations
         << " iterations (relative velocity change " << report.relative_change
         << " > " << parameters.nonlinear_tolerance << ", RMS velocity "
         << rms_velocity(current_values) << " m/s)";
    report.failure = text.str();
    step_anderson.reset();
    return report;
  }



  template <int dim>
  AndersonAcceleration *
  FlowSolver<dim>::start_anderson(std::optional<AndersonAcceleration> &local)
  {
    if (!parameters.anderson_acceleration)
      return nullptr;
    if (!parameters.anderson_across_steps)
      return &local.emplace(parameters.anderson_depth, is_velocity_dof);
    if (!step_anderson)
      step_anderson =
        std::make_unique<AndersonAcceleration>(parameters.anderson_depth, is_velocity_dof);
    step_anderson->start_solve(inertia_coefficient);
    if (steps_without_pairs > 0)
      {
        --steps_without_pairs;
        step_anderson->forget_pairs();
      }
    return step_anderson.get();
  }



  template <int dim>
  void
  FlowSolver<dim>::make_vertex_dof_table()
  {
    constexpr unsigned int n_components = dim + 1;
    vertex_dof_table.assign(dof_handler.get_triangulation().n_vertices() * n_components,
                            numbers::invalid_dof_index);
    std::vector<types::global_dof_index> cell_dofs(fe.n_dofs_per_cell());
    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        cell->get_dof_indices(cell_dofs);
        for (const unsigned int v : cell->vertex_indices())
          for (unsigned int c = 0; c < n_components; ++c)
            vertex_dof_table[cell->vertex_index(v) * n_components + c] =
              cell_dofs[fe.component_to_system_index(c, v)];
      }
  }



  template <int dim>
  AndersonVertexPairs
  FlowSolver<dim>::anderson_pairs_at_vertices() const
  {
    if (!step_anderson || !step_anderson->has_pairs())
      return {};
    return step_anderson->pairs(vertex_dof_table);
  }



  template <int dim>
  void
  FlowSolver<dim>::set_anderson_pairs_at_vertices(const AndersonVertexPairs &pairs)
  {
    if (!parameters.anderson_across_steps || pairs.empty())
      return;
    step_anderson =
      std::make_unique<AndersonAcceleration>(parameters.anderson_depth, is_velocity_dof);
    step_anderson->set_pairs(pairs, vertex_dof_table);
  }



  template <int dim>
  void
  FlowSolver<dim>::cell_rheology_fields(
    Vector<float> &strain_rate,
    Vector<float> &viscosity,
    Vector<float> &friction) const
  {
    const Triangulation<dim> &triangulation = dof_handler.get_triangulation();
    strain_rate.reinit(triangulation.n_active_cells());
    viscosity.reinit(triangulation.n_active_cells());
    friction.reinit(triangulation.n_active_cells());

    FEValues<dim>       cell_values(mapping,
                              fe,
                              quadrature,
                              update_values | update_gradients |
                                update_JxW_values);
    const unsigned int  n_q = quadrature.size();
    std::vector<double> point_strain_rate(n_q), point_viscosity(n_q);
    Vector<double>      local_solution(fe.n_dofs_per_cell());

    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        cell_values.reinit(cell);
        cell->get_dof_values(current_values, local_solution);
        evaluate_rheology(cell_values,
                          local_solution,
                          point_viscosity,
                          &point_strain_rate);

        double measure = 0., strain_rate_integral = 0., viscosity_integral = 0.;
        for (unsigned int q = 0; q < n_q; ++q)
          {
            const double dx = cell_values.JxW(q);
            measure += dx;
            strain_rate_integral += point_strain_rate[q] * dx;
            viscosity_integral += point_viscosity[q] * dx;
          }
        strain_rate[cell->active_cell_index()] = strain_rate_integral / measure;
        viscosity[cell->active_cell_index()]   = viscosity_integral / measure;

        // The friction at the cell's mean strain rate and mean nodal
        // pressure (the centroid value for P1 pressure).
        RheologyInput input;
        unsigned int  n_pressure = 0;
        for (unsigned int i = 0; i < fe.n_dofs_per_cell(); ++i)
          if (fe.system_to_component_index(i).first == dim)
            {
              input.pressure += local_solution[i];
              ++n_pressure;
            }
        input.pressure /= n_pressure;
        input.strain_rate = strain_rate_integral / measure;
        if (!cell_accumulated_strain.empty())
          input.accumulated_strain = cell_accumulated_strain[cell->active_cell_index()];
        friction[cell->active_cell_index()] = rheology.friction_coefficient(input);
      }
  }



  template <int dim>
  Vector<double>
  FlowSolver<dim>::solution_vector() const
  {
    return current_values;
  }



  template class FlowSolver<2>;
  template CompressedRows
  dirichlet_sparsity_pattern(const DoFHandler<2> &, const AffineConstraints<double> &);
} // namespace PFEM
