#include <deal.II/base/index_set.h>
#include <deal.II/base/symmetric_tensor.h>

#include <deal.II/dofs/dof_renumbering.h>
#include <deal.II/dofs/dof_tools.h>

#include <deal.II/fe/fe_simplex_p.h>

#include <deal.II/lac/dynamic_sparsity_pattern.h>
#include <deal.II/lac/solver_control.h>
#include <deal.II/lac/trilinos_precondition.h>
#include <deal.II/lac/trilinos_solver.h>

#include <pfem/flow_solver.h>

#include <algorithm>
#include <cmath>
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



    /// Every pair of vertices of a simplex is an edge.
    template <typename CellIterator>
    double
    longest_edge(const CellIterator &cell)
    {
      double longest_squared = 0.;
      for (unsigned int a = 0; a < cell->n_vertices(); ++a)
        for (unsigned int b = a + 1; b < cell->n_vertices(); ++b)
          longest_squared = std::max(longest_squared,
                                     cell->vertex(a).distance_square(
                                       cell->vertex(b)));
      return std::sqrt(longest_squared);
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
          std::string info = text.str();
          std::replace(info.begin(), info.end(), '\n', ' ');
          return std::string(deal_ii_exception->get_exc_name()) + ": " + info;
        }
      return exception.what();
    }
  } // namespace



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
    scratch.dof_indices.resize(n);
    scratch.dof_component.resize(n);
    for (unsigned int i = 0; i < n; ++i)
      scratch.dof_component[i] = fe.system_to_component_index(i).first;

    const unsigned int n_q = quadrature.size();
    scratch.viscosity.resize(n_q);
    scratch.explicit_force.resize(n_q);
    scratch.previous_pressure.resize(n_q);
    scratch.body_force_values.resize(n_q, Vector<double>(dim));
    scratch.phi.resize(n);
    scratch.grad_phi.resize(n);
    scratch.local_solution.reinit(n);
    scratch.local_previous_solution.reinit(n);
    scratch.matrix.reinit(n, n);
    scratch.rhs.reinit(n);
  }



  template <int dim>
  void
  FlowSolver<dim>::setup(const Triangulation<dim> &triangulation,
                         const FlowProblem<dim>   &flow_problem)
  {
    problem = flow_problem;

    const bool transient = problem.time_step > 0.;
    inertia_coefficient =
      transient ? problem.density / problem.time_step : 0.;
    compressibility_coefficient =
      transient ? 1. / (problem.bulk_modulus * problem.time_step) : 0.;

    UpdateFlags flags = update_values | update_gradients | update_JxW_values;
    if (problem.body_force != nullptr)
      flags |= update_quadrature_points;
    fe_values = std::make_unique<FEValues<dim>>(mapping, fe, quadrature, flags);

    dof_handler.reinit(triangulation);
    dof_handler.distribute_dofs(fe);
    DoFRenumbering::Cuthill_McKee(dof_handler);

    is_velocity_dof.assign(dof_handler.n_dofs(), false);
    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        cell->get_dof_indices(scratch.dof_indices);
        for (unsigned int i = 0; i < scratch.dof_indices.size(); ++i)
          if (scratch.dof_component[i] < dim)
            is_velocity_dof[scratch.dof_indices[i]] = true;
      }

    constraints.clear();
    if (problem.make_constraints)
      problem.make_constraints(dof_handler, constraints);
    constraints.close();

    DynamicSparsityPattern sparsity(dof_handler.n_dofs());
    DoFTools::make_sparsity_pattern(dof_handler,
                                    sparsity,
                                    constraints,
                                    /*keep_constrained_dofs=*/false);

    const IndexSet all_dofs = complete_index_set(dof_handler.n_dofs());
    system_matrix.reinit(all_dofs, all_dofs, sparsity, MPI_COMM_WORLD);
    system_rhs.reinit(all_dofs, MPI_COMM_WORLD);
    solution.reinit(all_dofs, MPI_COMM_WORLD);
    previous_solution.reinit(all_dofs, MPI_COMM_WORLD);

    current_values.reinit(dof_handler.n_dofs());
    previous_values.reinit(dof_handler.n_dofs());
  }



  template <int dim>
  void
  FlowSolver<dim>::set_previous_state(
    const std::vector<Tensor<1, dim>> &vertex_velocity,
    const std::vector<double>         &vertex_pressure)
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
                const auto edge = cell->line(index - cell->n_vertices());
                value = 0.5 * (vertex_value(edge->vertex_index(0), component) +
                               vertex_value(edge->vertex_index(1), component));
              }
            previous_values[scratch.dof_indices[i]] = value;
          }
      }

    current_values    = previous_values;
    previous_solution = previous_values;
    solution          = previous_values;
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

    std::vector<types::global_dof_index> dof_indices(fe.n_dofs_per_cell());
    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        cell->get_dof_indices(dof_indices);
        for (const unsigned int v : cell->vertex_indices())
          {
            const unsigned int vertex = cell->vertex_index(v);
            for (unsigned int c = 0; c < dim; ++c)
              vertex_velocity[vertex][c] =
                current_values[dof_indices[fe.component_to_system_index(c, v)]];
            vertex_pressure[vertex] =
              current_values[dof_indices[fe.component_to_system_index(dim, v)]];
          }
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
        RheologyInput  input;
        for (unsigned int i = 0; i < cell_values.dofs_per_cell; ++i)
          {
            const unsigned int component = scratch.dof_component[i];
            if (component < dim)
              velocity_gradient[component] +=
                local_solution[i] * cell_values.shape_grad(i, q);
            else
              input.pressure +=
                local_solution[i] * cell_values.shape_value(i, q);
          }
        input.strain_rate = effective_strain_rate(velocity_gradient);
        viscosity[q]      = rheology.evaluate(input).viscosity;
        if (strain_rate != nullptr)
          (*strain_rate)[q] = input.strain_rate;
      }
  }



  template <int dim>
  double
  FlowSolver<dim>::stabilisation_parameter(
    const typename DoFHandler<dim>::active_cell_iterator &cell,
    const double                                          mean_viscosity) const
  {
    if (parameters.discretisation != Discretisation::p1p1_pspg)
      return 0.;
    const double h = longest_edge(cell);
    return 1. / (parameters.pspg_viscous_constant * mean_viscosity / (h * h) +
                 parameters.pspg_inertia_constant * inertia_coefficient);
  }



  template <int dim>
  void
  FlowSolver<dim>::assemble_cell_system(
    const typename DoFHandler<dim>::active_cell_iterator &cell)
  {
    const FEValues<dim> &values  = *fe_values;
    const unsigned int   n       = values.dofs_per_cell;
    const unsigned int   n_q     = values.n_quadrature_points;
    const double         inertia = inertia_coefficient;
    const double         compressibility = compressibility_coefficient;

    evaluate_rheology(values, scratch.local_solution, scratch.viscosity, nullptr);
    double viscosity_integral = 0., measure = 0.;
    for (unsigned int q = 0; q < n_q; ++q)
      {
        viscosity_integral += scratch.viscosity[q] * values.JxW(q);
        measure += values.JxW(q);
      }
    const double tau = stabilisation_parameter(cell, viscosity_integral / measure);

    // The explicit momentum forcing f + rho/dt v_n and the old pressure.
    if (problem.body_force != nullptr)
      problem.body_force->vector_value_list(values.get_quadrature_points(),
                                            scratch.body_force_values);
    for (unsigned int q = 0; q < n_q; ++q)
      {
        Tensor<1, dim> &force = scratch.explicit_force[q];
        for (unsigned int c = 0; c < dim; ++c)
          force[c] = problem.body_force ? scratch.body_force_values[q][c] : 0.;
        scratch.previous_pressure[q] = 0.;
        if (inertia == 0. && compressibility == 0.)
          continue;
        for (unsigned int i = 0; i < n; ++i)
          {
            const unsigned int component = scratch.dof_component[i];
            const double value = scratch.local_previous_solution[i] *
                                 values.shape_value(i, q);
            if (component < dim)
              force[component] += inertia * value;
            else
              scratch.previous_pressure[q] += value;
          }
      }

    FullMatrix<double> &matrix = scratch.matrix;
    Vector<double>     &rhs    = scratch.rhs;
    matrix                     = 0.;
    rhs                        = 0.;
    const std::vector<unsigned int> &component = scratch.dof_component;
    std::vector<double>             &phi       = scratch.phi;
    std::vector<Tensor<1, dim>>     &grad_phi  = scratch.grad_phi;

    for (unsigned int q = 0; q < n_q; ++q)
      {
        const double dx = values.JxW(q);
        const double mu = scratch.viscosity[q] * dx;
        for (unsigned int i = 0; i < n; ++i)
          {
            phi[i]      = values.shape_value(i, q);
            grad_phi[i] = values.shape_grad(i, q);
          }
        const Tensor<1, dim> &force = scratch.explicit_force[q];

        for (unsigned int i = 0; i < n; ++i)
          {
            const unsigned int ci = component[i];
            const Tensor<1, dim> &gi = grad_phi[i];
            if (ci < dim) // momentum test function phi_i e_ci
              {
                for (unsigned int j = 0; j < n; ++j)
                  {
                    const unsigned int cj = component[j];
                    const Tensor<1, dim> &gj = grad_phi[j];
                    if (cj < dim)
                      {
                        // 2 mu (d(v):d(w) - div v div w / 3) + rho/dt v.w
                        double a = mu * (gi[cj] * gj[ci] -
                                         (2. / 3.) * gi[ci] * gj[cj]);
                        if (ci == cj)
                          a += mu * (gi * gj) + inertia * dx * phi[i] * phi[j];
                        matrix(i, j) += a;
                      }
                    else
                      matrix(i, j) -= phi[j] * gi[ci] * dx;
                  }
                rhs(i) += phi[i] * force[ci] * dx;
              }
            else // mass test function q_i, with the PSPG residual
              {
                for (unsigned int j = 0; j < n; ++j)
                  {
                    const unsigned int cj = component[j];
                    if (cj < dim)
                      matrix(i, j) -= (phi[i] * grad_phi[j][cj] +
                                       tau * inertia * phi[j] * gi[cj]) *
                                      dx;
                    else
                      matrix(i, j) -= (compressibility * phi[i] * phi[j] +
                                       tau * (gi * grad_phi[j])) *
                                      dx;
                  }
                rhs(i) -= (compressibility * scratch.previous_pressure[q] *
                             phi[i] +
                           tau * (force * gi)) *
                          dx;
              }
          }
      }
  }



  template <int dim>
  void
  FlowSolver<dim>::assemble_system()
  {
    system_matrix = 0.;
    system_rhs    = 0.;

    const bool need_iterate  = !rheology.is_linear();
    const bool need_previous = inertia_coefficient != 0. ||
                               compressibility_coefficient != 0.;
    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        fe_values->reinit(cell);
        cell->get_dof_indices(scratch.dof_indices);
        for (unsigned int i = 0; i < scratch.dof_indices.size(); ++i)
          {
            if (need_iterate)
              scratch.local_solution[i] = current_values[scratch.dof_indices[i]];
            if (need_previous)
              scratch.local_previous_solution[i] =
                previous_values[scratch.dof_indices[i]];
          }
        assemble_cell_system(cell);
        constraints.distribute_local_to_global(scratch.matrix,
                                               scratch.rhs,
                                               scratch.dof_indices,
                                               system_matrix,
                                               system_rhs);
      }
    system_matrix.compress(VectorOperation::add);
    system_rhs.compress(VectorOperation::add);
  }



  template <int dim>
  unsigned int
  FlowSolver<dim>::solve_linear_system()
  {
    unsigned int iterations = 0;
    if (parameters.linear_solver == LinearSolverKind::direct)
      {
        SolverControl control(1, 0., /*log_history=*/false, /*log_result=*/false);
        TrilinosWrappers::SolverDirect::AdditionalData data(
          false, parameters.direct_solver_package);
        TrilinosWrappers::SolverDirect solver(control, data);
        solver.solve(system_matrix, solution, system_rhs);
      }
    else
      {
        SolverControl control(parameters.max_linear_iterations,
                              parameters.linear_tolerance *
                                system_rhs.l2_norm(),
                              /*log_history=*/false,
                              /*log_result=*/false);
        TrilinosWrappers::PreconditionILU preconditioner;
        preconditioner.initialize(
          system_matrix,
          TrilinosWrappers::PreconditionILU::AdditionalData(
            parameters.ilu_fill));
        TrilinosWrappers::SolverGMRES solver(control);
        solver.solve(system_matrix, solution, system_rhs, preconditioner);
        iterations = control.last_step();
      }
    constraints.distribute(solution);
    return iterations;
  }



  template <int dim>
  double
  FlowSolver<dim>::relative_velocity_change(
    const Vector<double> &old_values,
    const Vector<double> &new_values) const
  {
    double change_squared = 0., norm_squared = 0.;
    for (unsigned int i = 0; i < new_values.size(); ++i)
      if (is_velocity_dof[i])
        {
          const double difference = new_values[i] - old_values[i];
          change_squared += difference * difference;
          norm_squared += new_values[i] * new_values[i];
        }
    if (change_squared == 0.)
      return 0.;
    return std::sqrt(change_squared / norm_squared);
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

    for (unsigned int k = 1; k <= max_iterations; ++k)
      {
        report.nonlinear_iterations = k;
        assemble_system();
        try
          {
            report.linear_iterations += solve_linear_system();
          }
        catch (const SolverControl::NoConvergence &failure)
          {
            report.failure = "linear solver did not converge in " +
                             std::to_string(failure.last_step) +
                             " iterations (residual " +
                             std::to_string(failure.last_residual) + ")";
            return report;
          }
        catch (const std::exception &failure)
          {
            report.failure = "linear solve failed: " + describe(failure);
            return report;
          }

        if (!std::isfinite(solution.l2_norm()))
          {
            report.failure = "the solution contains NaN or infinite values "
                             "(Picard iteration " +
                             std::to_string(k) + ")";
            return report;
          }

        old_values     = current_values;
        current_values = solution;
        report.relative_change =
          relative_velocity_change(old_values, current_values);
        if (rheology.is_linear() ||
            report.relative_change <= parameters.nonlinear_tolerance)
          {
            report.converged = true;
            return report;
          }
      }

    std::ostringstream text;
    text << "Picard iteration did not converge in " << max_iterations
         << " iterations (relative velocity change " << report.relative_change
         << " > " << parameters.nonlinear_tolerance << ")";
    report.failure = text.str();
    return report;
  }



  template <int dim>
  void
  FlowSolver<dim>::cell_strain_rate_and_viscosity(
    Vector<float> &strain_rate,
    Vector<float> &viscosity) const
  {
    const Triangulation<dim> &triangulation = dof_handler.get_triangulation();
    strain_rate.reinit(triangulation.n_active_cells());
    viscosity.reinit(triangulation.n_active_cells());

    FEValues<dim>        cell_values(mapping,
                              fe,
                              quadrature,
                              update_values | update_gradients |
                                update_JxW_values);
    const unsigned int   n_q = quadrature.size();
    std::vector<double>  point_strain_rate(n_q), point_viscosity(n_q);
    Vector<double>       local_solution(fe.n_dofs_per_cell());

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
      }
  }



  template <int dim>
  Vector<double>
  FlowSolver<dim>::solution_vector() const
  {
    return current_values;
  }



  template class FlowSolver<2>;
} // namespace PFEM
