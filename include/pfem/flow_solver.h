#ifndef pfem_flow_solver_h
#define pfem_flow_solver_h

#include <deal.II/base/function.h>
#include <deal.II/base/quadrature_lib.h>
#include <deal.II/base/timer.h>

#include <deal.II/dofs/dof_handler.h>

#include <deal.II/fe/fe_system.h>
#include <deal.II/fe/fe_values.h>
#include <deal.II/fe/mapping_fe.h>

#include <deal.II/grid/tria.h>

#include <deal.II/lac/affine_constraints.h>
#include <deal.II/lac/full_matrix.h>
#include <deal.II/lac/trilinos_sparse_matrix.h>
#include <deal.II/lac/trilinos_vector.h>
#include <deal.II/lac/vector.h>

#include <pfem/block_amg_solver.h>
#include <pfem/parameters.h>
#include <pfem/rheology.h>

#include <algorithm>
#include <array>
#include <functional>
#include <memory>
#include <optional>


namespace PFEM
{
  /**
   * The data of one implicit step t_n -> t_n + dt of
   *
   *   rho (v - v_n)/dt - div(2 mu d'(v)) + grad p = f,
   *   (1/kappa) (p - p_n)/dt + div v = 0,
   *
   * on the current (fixed) mesh. dt = 0 means a steady Stokes problem (no
   * inertia and no compressibility terms).
   */
  template <int dim>
  struct FlowProblem
  {
    double density      = 1.;
    double bulk_modulus = std::numeric_limits<double>::infinity();
    double time_step    = 0.;

    /// Mean div v that the mass equation imposes [1/s] (0: the continuum's;
    /// a volume correction otherwise).
    double volumetric_strain_rate = 0.;
    /// P1-P1: share it out in proportion to each cell's strain rate at v_n,
    /// at most that strain rate (cells at rest get none); else uniform.
    bool volume_correction_by_strain_rate = false;

    /// Body force per unit volume, dim components (e.g. rho g).
    const Function<dim> *body_force = nullptr;

    /// The mesh's cells, and so its DoFs, follow the space (Remeshing/Cell
    /// order = particles). Only then does the P1-P1 assembly run on the
    /// threads of worker_pool(): each thread's rows are then a region of
    /// the mesh, as are the factorisation's subtrees; in CGAL's order the
    /// threads made both slower (doc/benchmark_notes.md).
    bool cells_follow_space = false;

    /// Builds the velocity Dirichlet constraints (called after DoF set-up).
    std::function<void(const DoFHandler<dim> &, AffineConstraints<double> &)>
      make_constraints;
  };

  struct FlowSolveReport
  {
    bool         converged            = false;
    unsigned int nonlinear_iterations = 0;
    /// Summed GMRES, BiCGSTAB or refinement steps (0 for plain direct solves).
    unsigned int linear_iterations    = 0;
    double       relative_change      = 0.; ///< of the last Picard update
    /// Accepted at Maximum nonlinear iterations without meeting the tolerance.
    bool         at_iteration_limit   = false;
    /// Flow solver/Chord stopping test: the last iteration was a chord step.
    bool         ended_on_chord       = false;
    std::string  failure;                  ///< why it did not converge
  };

  /// Looks up a known velocity for the edge between two vertices: returns
  /// false if there is none.
  template <int dim>
  using EdgeVelocity =
    std::function<bool(unsigned int vertex_a, unsigned int vertex_b, Tensor<1, dim> &value)>;

  /// A sparsity pattern as compressed rows, columns ascending in each row.
  struct CompressedRows
  {
    std::vector<int> row_start;
    std::vector<int> column;
    /// Per row, the first row with the same columns (the DoFs of one node).
    std::vector<int> first_equal_row;
  };

  /**
   * The sparsity pattern of the system on `dof_handler` when every one of
   * `constraints` is a Dirichlet value (no entries): a free DoF couples with
   * the free DoFs of its cells, a constrained one only with itself. This is
   * what DoFTools::make_sparsity_pattern() gives with keep_constrained_dofs
   * = false, built directly (test: stokes_convergence).
   */
  template <int dim>
  CompressedRows
  dirichlet_sparsity_pattern(const DoFHandler<dim>           &dof_handler,
                             const AffineConstraints<double> &constraints);

  /**
   * The secant pairs of Anderson acceleration at the mesh vertices (Flow
   * solver/Anderson across steps), so that a remesh can carry them with the
   * particles. Entry v * (dim + 1) + c of each vector is component c (the
   * velocity's, then the pressure) at vertex v.
   */
  struct AndersonVertexPairs
  {
    /// Velocity and pressure norms behind the residuals' weights.
    std::array<double, 2> weight_norms = {{0., 0.}};
    /// rho/dt of the steps the pairs come from.
    double                           inertia_coefficient = 0.;
    std::vector<std::vector<double>> residual_differences;
    std::vector<std::vector<double>> image_differences;

    bool
    empty() const
    {
      return residual_differences.empty();
    }
  };

  class AndersonAcceleration;

  /**
   * Velocity-pressure solver on a simplex mesh. Discretisation: stabilised
   * P1-P1 (PSPG) or Taylor-Hood P2-P1, chosen in the parameters. Picard
   * iteration on the viscosity of the rheology. Trilinos matrix and vectors.
   *
   * Usage per step: setup(tria, problem) builds DoFs, constraints and the
   * sparsity pattern (or reuse_mesh(problem), if only the vertices of the
   * last mesh moved); set_previous_state() gives v_n, p_n (and the initial
   * Picard guess); solve() runs the nonlinear iteration.
   */
  template <int dim>
  class FlowSolver
  {
  public:
    FlowSolver(const Parameters::FlowSolver &parameters,
               const Rheology               &rheology);

    ~FlowSolver();

    void
    setup(const Triangulation<dim> &triangulation,
          const FlowProblem<dim>   &problem);

    /**
     * The same mesh as at the last setup(), with moved vertices: keep the
     * DoFs, the sparsity pattern and the solver's symbolic analysis, and
     * renew the coefficients, the geometry and the constraint values. The
     * results are those of a new setup() on the moved mesh.
     */
    void
    reuse_mesh(const FlowProblem<dim> &problem);

    /// Time assembly and linear solves in sections of this timer.
    void
    set_timer(TimerOutput &timer_output)
    {
      timer = &timer_output;
    }

    /**
     * Set v_n and p_n from values at the mesh vertices (indexed as the
     * triangulation's vertices). A Taylor-Hood edge takes the value that
     * edge_velocity gives for its two end vertices, if it gives one, else
     * the mean of the two. Also the initial guess of the Picard iteration.
     */
    void
    set_previous_state(const std::vector<Tensor<1, dim>> &vertex_velocity,
                       const std::vector<double>         &vertex_pressure,
                       const EdgeVelocity<dim>           &edge_velocity = {});

    /// Accumulated shear strain at the vertices (only for laws that read
    /// it); each cell uses the mean of its vertices. Call after setup().
    void
    set_accumulated_strain(const std::vector<double> &vertex_strain);

    FlowSolveReport
    solve();

    /// Anderson across steps: the pairs the next solve would start from, at
    /// the vertices (empty if there are none).
    AndersonVertexPairs
    anderson_pairs_at_vertices() const;

    /// The same on a new mesh, after setup(): a vertex that had none (a new
    /// particle) gets zeros.
    void
    set_anderson_pairs_at_vertices(const AndersonVertexPairs &pairs);

    /// Anderson across steps: solves whose carried pairs made the first
    /// iterate worse, so that the iteration went back to the first one.
    unsigned long
    anderson_carry_fallbacks() const
    {
      return carry_fallbacks;
    }

    /// Velocity and pressure of the solution at every vertex.
    void
    extract_vertex_values(std::vector<Tensor<1, dim>> &vertex_velocity,
                          std::vector<double>         &vertex_pressure) const;

    /// Taylor-Hood: the velocity of the solution at the middle of every
    /// edge, with the edge's two end vertices. Empty for P1-P1.
    std::vector<std::pair<std::array<unsigned int, 2>, Tensor<1, dim>>>
    edge_velocities() const;

    /// Per active cell: mean effective strain rate, viscosity and friction
    /// coefficient of the last iterate (for output and for the particle
    /// state).
    void
    cell_rheology_fields(Vector<float> &strain_rate,
                         Vector<float> &viscosity,
                         Vector<float> &friction) const;

    const DoFHandler<dim> &
    get_dof_handler() const
    {
      return dof_handler;
    }

    const Mapping<dim> &
    get_mapping() const
    {
      return mapping;
    }

    /// The solution as a serial deal.II vector (for output and errors).
    Vector<double>
    solution_vector() const;

    unsigned int
    n_dofs() const
    {
      return dof_handler.n_dofs();
    }

    /// Meshes on which a solve of Direct solver package =
    /// Supernodal_LDLT_single did not refine to Direct backward error, so
    /// that it and the mesh's later solves used the double-precision factor.
    unsigned long
    single_precision_fallbacks() const;

  private:
    /// The time-step coefficients of a new problem, and the FEValues of the
    /// general (Taylor-Hood) path.
    void
    set_problem(const FlowProblem<dim> &problem);

    /// Constraints of the wall DoFs, from problem.make_constraints.
    void
    make_constraints();

    /// A scope of `timer` for this section, or nothing without a timer.
    std::optional<TimerOutput::Scope>
    timer_scope(const std::string &section);

    TimerOutput *timer = nullptr;

    /// Linear solver = block AMG.
    BlockAMGSolver block_amg;

    /// Eigen's direct solvers (Direct solver package = Eigen_*).
    struct EigenSolvers;
    std::unique_ptr<EigenSolvers> eigen;
    /// Returns the BiCGSTAB iterations if an earlier factor was reused
    /// (reuse_factor and one exists), else the refinement steps of an LDLT
    /// solve (NumericalFailure if refinement does not reach Direct
    /// backward error).
    unsigned int
    solve_with_eigen(const bool reuse_factor);

    /// rho/dt if the PSPG residual includes the inertia term, else 0.
    double
    pspg_inertia_coefficient() const
    {
      return parameters.pspg_inertia_residual ? inertia_coefficient : 0.;
    }

    void
    assemble_system();

    unsigned int
    solve_linear_system();

    /// Picard iteration k: assembly and linear solve, their linear
    /// iterations added to the report; previous_change is the relative
    /// change of iteration k - 1 (0 for the first). Returns why it failed,
    /// or "".
    std::string
    assemble_and_solve(const unsigned int k, double previous_change, FlowSolveReport &report);

    /// The package of the factor that solve_with_eigen() uses on this mesh.
    DirectSolverPackage
    factor_package() const;

    /// Flow solver/Chord stopping test, after the assembly of iteration k:
    /// whether the chord step from the current iterate passes the stopping
    /// test; if so, it is the solution.
    bool
    accept_chord_step(unsigned int k, double previous_change);

    /// x + D F^-1 D (b - A x) for the current iterate x and the system just
    /// assembled at it, with F the held LDLT factor of the last solve's
    /// scaled matrix and D that scaling (equilibrate_system()).
    Vector<double>
    chord_iterate();

    /// Viscosity (and, if wanted, effective strain rate) at the quadrature
    /// points of the cell cell_values is on, from its local solution values.
    void
    evaluate_rheology(const FEValues<dim>  &cell_values,
                      const Vector<double> &local_solution,
                      std::vector<double>  &viscosity,
                      std::vector<double>  *strain_rate) const;

    /// The viscosity of the rheology for this velocity gradient and
    /// pressure in cell cell_index; its effective strain rate too, if asked.
    double
    viscosity_at(const Tensor<2, dim> &velocity_gradient,
                 const double          pressure,
                 const unsigned int    cell_index,
                 double               *strain_rate = nullptr) const;

    /// The same from the effective strain rate.
    double
    viscosity_for(const double       strain_rate,
                  const double       pressure,
                  const unsigned int cell_index) const;

    /// PSPG parameter tau_K of a cell with longest edge h (0 for
    /// Taylor-Hood).
    double
    stabilisation_parameter(const double h, const double mean_viscosity) const;

    /// The cell matrix and right-hand side of the cell fe_values is on, by
    /// quadrature (Taylor-Hood; P1-P1 uses assemble_linear_cell()).
    void
    assemble_cell_system(
      const typename DoFHandler<dim>::active_cell_iterator &cell);

    /// tau_K for this iteration: from the step's first iterate if the
    /// parameters lag it (Flow solver/Lag stabilisation), else from this
    /// iterate.
    double
    step_stabilisation_parameter(const unsigned int cell_index,
                                 const double       h,
                                 const double       mean_viscosity);

    /// f + rho/dt v_n and p_n at the quadrature points `points`, with
    /// shape_value(i, q) the value of cell DoF i at point q.
    template <typename ShapeValue>
    void
    evaluate_explicit_terms(const std::vector<Point<dim>> &points,
                            const ShapeValue              &shape_value);

    /// Base shape function values and gradients at quadrature point q.
    void
    load_shape_functions(const unsigned int q);

    /// Viscous and PSPG pressure-Laplacian terms, with the given weights
    /// (viscosity resp. tau, times the integration weight).
    void
    add_gradient_terms(const double viscosity_weight,
                       const double stabilisation_weight);

    /// P1-P1 on an affine simplex: what a cell's system needs besides the
    /// iterate. Gradients are constant, so every term is a gradient times an
    /// integral of at most two shape function values.
    struct LinearCell
    {
      static constexpr unsigned int n = dim + 1; ///< vertices
      std::array<types::global_dof_index, n *(dim + 1)> dofs;
      /// The global DoFs of velocity component c at vertex a, [c * n + a],
      /// and of the pressure at vertex a.
      std::array<types::global_dof_index, n * dim> velocity_dofs;
      std::array<types::global_dof_index, n>       pressure_dofs;
      std::array<unsigned int, n>                  vertices; ///< triangulation indices
      bool                                            has_constrained_dof;
      double                                          longest_edge;
      std::array<Tensor<1, dim>, n>                   gradient;
      double                                          mass[n][n];
      double                                          mean[n];
      double                                          previous_pressure_moment[n];
      Tensor<1, dim>                                  force_moment[n];
      Tensor<1, dim>                                  pspg_force_integral;
      double volume_source = 0.; ///< div v imposed on the cell [1/s]
    };

    /// Each cell's share of FlowProblem::volumetric_strain_rate (in
    /// LinearCell::volume_source), from v_n.
    void
    distribute_volume_correction();

    /// Fill linear_cells and linear_cell_JxW: once per solve, as they
    /// depend on the mesh, v_n, p_n and the step only.
    void
    compute_linear_cells();

    /// compute_linear_cells() for cells [begin, end). With a constant body
    /// force it uses no scratch: threads may run it side by side.
    void
    compute_linear_cells(const unsigned int begin, const unsigned int end);

    /// Quadrature points of a P1-P1 cell (3 in 2d, 4 in 3d).
    static constexpr unsigned int max_quadrature_points = 8;

    /// A P1-P1 cell's explicit terms at its quadrature points.
    struct LinearCellForces
    {
      std::array<Tensor<1, dim>, max_quadrature_points> explicit_force;
      std::array<Tensor<1, dim>, max_quadrature_points> pspg_force; ///< of the PSPG residual
      std::array<double, max_quadrature_points>         previous_pressure;
    };

    /// The affine geometry of P1 cell `cell`: data.gradient,
    /// data.longest_edge, JxW[q] and, with a body force,
    /// scratch.quadrature_points.
    void
    compute_linear_cell_geometry(const std::vector<Point<dim>> &vertices,
                                 LinearCell                    &data,
                                 double                        *JxW);

    /// evaluate_explicit_terms() for a P1-P1 cell and a constant body force.
    void
    evaluate_linear_explicit_terms(const LinearCell &data, LinearCellForces &forces) const;

    /// The DoFs and vertices of every P1-P1 cell in linear_cells; they stay
    /// valid until the next setup().
    void
    store_linear_cell_dofs();

    /// The P1-P1 cell matrix and right-hand side from linear_cells and the
    /// iterate: no FEValues, no DoF lookup. Without the viscous block if
    /// with_viscous_block is false. Returns the cell's viscosity.
    struct LinearCellViscosity;
    LinearCellViscosity
    assemble_linear_cell(const unsigned int cell_index, const bool with_viscous_block = true);

    /// The viscosity of P1-P1 cell cell_index at the iterate: its integral
    /// and that of its strain-rate derivative, with the cell's constant
    /// velocity gradient and strain rate.
    struct LinearCellViscosity
    {
      double         integral            = 0.;
      double         derivative_integral = 0.;
      double         measure             = 0.;
      Tensor<2, dim> velocity_gradient;
      double         strain_rate = 0.;
    };

    /// linear_cell_viscosities at the iterate (cells split between the
    /// threads of row_partition).
    void
    compute_linear_cell_viscosities();

    /// linear_cell_viscosities[c] for c in [begin, end).
    void
    compute_linear_cell_viscosities(const unsigned int begin, const unsigned int end);

    /// The constant velocity gradient of P1-P1 cell cell_index in `values`.
    Tensor<2, dim>
    linear_cell_velocity_gradient(const unsigned int cell_index, const Vector<double> &values) const;

    /// Whether the later Picard iterations re-add only the viscous block
    /// (Flow solver/Reassemble viscous part only, and it applies).
    bool
    reassembles_viscous_part_only() const;

    /// Whether the matrix has the Newton term (Flow solver/Newton fraction
    /// > 0, P1-P1 and a nonlinear law).
    bool
    uses_newton_term() const;

    /// The terms of a P1-P1 cell but the viscous block, entry by entry:
    /// add(i, j, entry) and add_rhs(i, value) for cell DoFs i, j, with the
    /// PSPG weight tau |K|.
    template <typename AddEntry, typename AddRhs>
    void
    for_each_linear_element_entry(const LinearCell &cell,
                                  const double      tau,
                                  const double      pspg_weight,
                                  AddEntry        &&add,
                                  AddRhs          &&add_rhs) const;

    /// All terms of a P1-P1 cell, from integrated weights.
    void
    add_linear_element_terms(const LinearCell &cell,
                             const double      viscosity_integral,
                             const double      measure,
                             const double      tau);

    /// Terms with shape function values at quadrature point q: mass,
    /// divergence, PSPG inertia coupling, compressibility, right-hand side.
    void
    add_value_terms(const unsigned int q, const double dx, const double tau);

    /// The Epetra arrays of system_matrix and system_rhs, fetched once per
    /// assembly. Serial: their local indices are the DoF indices (checked).
    struct SystemArrays
    {
      int    *row_start;
      int    *column;
      double *value;
      double *rhs;
      bool    sorted; ///< columns ascending in each row

      /// The entry (row, column) in `column`, or nullptr if not stored.
      const int *
      find(const int row, const int col) const
      {
        const int *begin = column + row_start[row], *end = column + row_start[row + 1];
        const int *entry = sorted ? std::lower_bound(begin, end, col) : std::find(begin, end, col);
        return entry != end && *entry == col ? entry : nullptr;
      }
    };

    SystemArrays
    system_arrays();

    /// Whether the rows of system_matrix are sorted (found once per mesh).
    std::optional<bool> rows_sorted;

    /// Where each row's diagonal entry lies in the CSR values
    /// (absent_position: not stored), found once per mesh.
    std::vector<int> diagonal_positions;
    /// equilibrate_system()'s |A_ii|, and those of the velocity rows only
    /// (0 on pressure rows), kept to spare the allocations.
    std::vector<double> equilibration_diagonal;
    std::vector<double> equilibration_velocity_diagonal;

    /// Rows [begin, end) of the system.
    struct RowRange
    {
      int begin;
      int end;

      bool
      contains(const types::global_dof_index row) const
      {
        return int(row) >= begin && int(row) < end;
      }
    };

    /// The rows split into one range per thread of worker_pool() (a single
    /// range on one thread or a small system), with about as many matrix
    /// entries each, and for each range the P1-P1 cells with a DoF in it,
    /// in ascending order. A thread that adds the cells of its range, in
    /// that order, to its own rows gives every entry the sums of the serial
    /// loop: the same bits for any number of threads. Found once per mesh;
    /// several ranges only if FlowProblem::cells_follow_space, so that each
    /// range is a region of the mesh, and without the Newton term (whose
    /// cell terms go through the scratch).
    struct RowPartition
    {
      struct Cell
      {
        unsigned int index;
        bool         inside; ///< every DoF of the cell in the range
      };
      std::vector<RowRange>          ranges;
      std::vector<std::vector<Cell>> cells; ///< P1-P1 only
    } row_partition;

    /// row_partition.ranges, if not found yet on this mesh.
    void
    make_row_ranges(const SystemArrays &arrays);

    /// row_partition.cells, if not found yet on this mesh (P1-P1), and
    /// every cell's entry positions.
    void
    make_row_range_cells(const SystemArrays &arrays);

    /// cell_entry_positions of every P1-P1 cell not found yet.
    void
    find_linear_cell_entry_positions(const SystemArrays &arrays);

    /// job(range, t) for every range t of row_partition: on the pool if
    /// there are several.
    void
    for_each_row_range(const std::function<void(const RowRange &, unsigned int)> &job) const;

    /// job(begin, end) for as many consecutive P1-P1 cell blocks as there
    /// are row ranges, on the pool if there are several.
    void
    for_each_cell_block(const std::function<void(unsigned int, unsigned int)> &job) const;

    /// Below this many rows per thread the assembly stays on one thread.
    static constexpr int min_rows_per_thread = 500;

    /// Add the cell matrix and right-hand side (local DoFs in
    /// scratch.dof_indices) to the system.
    void
    add_cell_to_system(const unsigned int  cell_index,
                       const bool          has_constrained_dof,
                       const SystemArrays &arrays);

    /// P1-P1 assembly in two parts: the first iteration of a solve stores
    /// every term but the viscous block (fixed over the iterations when
    /// tau_K is lagged); each iteration adds the iterate's viscous block to
    /// that copy.
    void
    assemble_linear_system_by_parts(const SystemArrays &arrays);

    /// assemble_linear_cell(cell_index, false) and add_cell_to_system() in
    /// one pass: the same values, added straight into the CSR arrays of the
    /// rows in `rows` (all of the cell's if `inside`), with the lagged
    /// tau_K. Uses no scratch: threads may run it side by side.
    void
    add_linear_cell_without_viscous_block(const unsigned int  cell_index,
                                          const SystemArrays &arrays,
                                          const RowRange     &rows,
                                          const bool          inside) const;


    /// Add 2 mu_K times the viscous block of P1-P1 cell cell_index to the
    /// rows in `rows` (all of them if `inside`, the cell's DoFs being in
    /// `rows`). Uses no scratch: threads may run it side by side.
    void
    add_linear_viscous_block(const unsigned int  cell_index,
                             const double        viscosity_integral,
                             const SystemArrays &arrays,
                             const RowRange     &rows,
                             const bool          inside) const;

    /// The condensation of add_cell_to_system() for a cell with constrained
    /// DoFs: the cell matrix (row by row) and right-hand side of DoFs
    /// `dofs` into the rows in `rows`. The cell's entry positions must be
    /// known.
    void
    add_condensed_cell(const unsigned int             cell_index,
                       const types::global_dof_index *dofs,
                       const int                      n,
                       const double                  *matrix,
                       const double                  *cell_rhs,
                       const SystemArrays            &arrays,
                       const RowRange                &rows) const;

    /// Flow solver/Newton fraction kappa > 0: add kappa times the Newton
    /// term of P1-P1 cell cell_index to the matrix, and the same term times
    /// the iterate to the right-hand side, so that the solution is the next
    /// (damped) Newton iterate.
    void
    add_linear_tangent_block(const unsigned int         cell_index,
                             const LinearCellViscosity &viscosity,
                             const SystemArrays        &arrays);

    /// Where each entry of the cell matrix goes in the CSR values (found
    /// once per mesh). `constrained` flags the local DoFs (nullptr: none);
    /// the columns a constrained DoF drops get absent_position.
    void
    find_cell_entry_positions(const bool         *constrained,
                              const SystemArrays &arrays,
                              int                *position) const;
    /// find_cell_entry_positions() for a row that has the columns of an
    /// earlier row of the cell: copy that row's positions (returns false if
    /// there is none).
    bool
    copy_positions_of_equal_row(const int           i,
                                const bool         *constrained,
                                const SystemArrays &arrays,
                                int                *position) const;
    static constexpr int unset_position  = -1;
    static constexpr int absent_position = -2;
    /// Local scratch size of add_cell_to_system() (Taylor-Hood in 3D: 34).
    static constexpr unsigned int max_dofs_per_cell = 40;

    /// True if every constrained DoF has a value only (no entries).
    bool
    constraints_are_dirichlet_only() const;

    /// The system matrix with dirichlet_sparsity_pattern().
    void
    reinit_system_matrix();

    /// Symmetric diagonal scaling of the system before the solve; with
    /// recompute_scaling false, the scaling of the last solve is applied.
    /// Returns whether every entry of the matrix and right-hand side is
    /// finite.
    bool
    equilibrate_system(const bool recompute_scaling);

    /// Sums over the velocity DoFs: of (a_i - b_i)^2, of a_i^2, and their
    /// number.
    struct VelocitySums
    {
      double       difference_squared = 0.;
      double       norm_squared       = 0.;
      unsigned int n_velocity         = 0;
    };
    VelocitySums
    velocity_sums(const Vector<double> &a, const Vector<double> &b) const;

    /// ||v_new - v_old|| / ||v_new|| over the velocity DoFs, the norm floored
    /// by Flow solver/Nonlinear velocity scale.
    double
    relative_velocity_change(const Vector<double> &old_values,
                             const Vector<double> &new_values) const;

    /// Whether the Picard iteration has converged after a relative change
    /// `change` that followed `previous_change` (0 before the second
    /// iteration): the change is within the tolerance, or, with Flow
    /// solver/Nonlinear error estimate, the error estimated from the
    /// contraction of the two is.
    bool
    picard_converged(double previous_change, double change) const;

    /// RMS value of the velocity DoFs (what Flow
    /// solver/Nonlinear velocity scale is compared with).
    double
    rms_velocity(const Vector<double> &values) const;

    const Parameters::FlowSolver &parameters;
    const Rheology               &rheology;
    FlowProblem<dim>              problem;

    const FESystem<dim>    fe;
    const MappingFE<dim>   mapping;
    const QGaussSimplex<dim> quadrature;

    DoFHandler<dim>           dof_handler;
    AffineConstraints<double> constraints;

    TrilinosWrappers::SparseMatrix system_matrix;
    TrilinosWrappers::MPI::Vector  system_rhs;
    TrilinosWrappers::MPI::Vector  solution;          ///< current iterate
    TrilinosWrappers::MPI::Vector  previous_solution; ///< v_n, p_n

    /// rho/dt and 1/(kappa dt) of the step; both 0 for steady Stokes.
    double inertia_coefficient         = 0.;
    double compressibility_coefficient = 0.;
    /// rho/T in tau: T the PSPG time scale, or dt without one (0: steady)
    double stabilisation_inertia = 0.;

    /// Serial copies of solution and previous_solution, read by the cell
    /// loops (fast element access).
    Vector<double> current_values;
    Vector<double> previous_values;

    std::vector<bool> is_velocity_dof;

    /// Anderson across steps: the acceleration kept from solve to solve on
    /// this mesh; after a solve whose pairs did not help, the next
    /// steps_without_pairs solves start without them (1, 2, 4, ... 64 in a
    /// row of such solves).
    std::unique_ptr<AndersonAcceleration> step_anderson;
    unsigned int                          carry_backoff       = 0;
    unsigned int                          steps_without_pairs = 0;
    unsigned long                         carry_fallbacks     = 0;

    /// The acceleration of this solve: the kept one, one of its own in
    /// `local`, or none (plain Picard).
    AndersonAcceleration *
    start_anderson(std::optional<AndersonAcceleration> &local);

    /// Per vertex and component (velocity, then pressure), its vertex DoF
    /// (invalid_dof_index for a vertex in no cell). Taylor-Hood's edge DoFs
    /// are not among them. Filled by make_vertex_dof_table() in setup(),
    /// after the DoFs are numbered.
    std::vector<types::global_dof_index> vertex_dof_table;
    void
    make_vertex_dof_table();

    /// True in the first nonlinear iteration of a solve.
    bool first_iteration = false;

    /// tau_K of each cell, from the first iteration of the solve.
    std::vector<double> lagged_stabilisation;

    /// assemble_linear_system_by_parts(): the system without its viscous
    /// block (CSR values, right-hand side).
    std::vector<double> fixed_matrix_values;
    std::vector<double> fixed_rhs_values;

    /// Each P1-P1 cell's viscosity at the iterate being assembled.
    std::vector<LinearCellViscosity> linear_cell_viscosities;

    /// Mean accumulated strain of each cell's vertices (empty: zero).
    std::vector<double> cell_accumulated_strain;

    /// The diagonal scaling of the last linear solve.
    TrilinosWrappers::MPI::Vector dof_scaling;

    /// Per DoF, the first DoF whose matrix row has the same columns (from
    /// reinit_system_matrix(); empty after the general path).
    std::vector<int> first_equal_row;

    /// Where each cell's matrix entries (row by row) lie in the value array
    /// of the Epetra matrix, found in the first assembly on a mesh and
    /// reused by the later ones (-1: not yet found). Cells with constrained
    /// DoFs go through the AffineConstraints path instead.
    std::vector<int> cell_entry_positions;

    /// P1-P1 only: per cell, and JxW at [cell * n_q + q].
    std::vector<LinearCell> linear_cells;
    bool                    linear_cell_dofs_stored = false;
    /// The body force's value if it is a Functions::ConstantFunction.
    std::optional<Vector<double>> constant_body_force;
    std::vector<double>     linear_cell_JxW;
    /// Base function of each cell DoF; the P1 base functions' values at the
    /// quadrature points, [q][a] (the same on every affine cell), and
    /// their constant gradients on the reference cell.
    std::vector<unsigned int>   dof_base_function;
    FullMatrix<double>          linear_shape_values;
    std::vector<Tensor<1, dim>> linear_reference_gradients;

    /// Created once per problem, for the general (Taylor-Hood) path only;
    /// the update flags depend on the problem.
    std::unique_ptr<FEValues<dim>> fe_values;

    /// Scratch of the cell loops, sized once per setup.
    struct CellScratch
    {
      std::vector<types::global_dof_index> dof_indices;
      std::vector<unsigned int>            dof_component;

      /// Cell DoF of velocity component c and base function a at
      /// [c * n_velocity_functions + a]; of pressure base function b at [b].
      std::vector<unsigned int> velocity_dof;
      std::vector<unsigned int> pressure_dof;

      /// Base shape functions at one quadrature point.
      std::vector<double>         velocity_phi;
      std::vector<Tensor<1, dim>> velocity_grad;
      std::vector<double>         pressure_phi;
      std::vector<Tensor<1, dim>> pressure_grad;

      std::vector<double>         viscosity;
      std::vector<Tensor<1, dim>> explicit_force;
      std::vector<Tensor<1, dim>> pspg_force; ///< forcing of the PSPG residual
      std::vector<double>         previous_pressure;
      std::vector<Vector<double>> body_force_values;
      std::vector<Point<dim>>     quadrature_points; ///< P1-P1 path only
      Vector<double>              local_solution;
      Vector<double>              local_previous_solution;
      FullMatrix<double>          matrix;
      Vector<double>              rhs;
    } scratch;
  };
} // namespace PFEM

#endif
