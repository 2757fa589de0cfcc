#ifndef pfem_parameters_h
#define pfem_parameters_h

#include <deal.II/base/parameter_handler.h>

#include <stdexcept>
#include <string>
#include <vector>

namespace PFEM
{
  using namespace dealii;

  /**
   * Thrown for bad user input: a malformed or inconsistent parameter file, a
   * value outside its allowed range, a missing file. The message is one line
   * that names the parameter (and the file) and what is allowed.
   */
  class InputError : public std::runtime_error
  {
  public:
    using std::runtime_error::runtime_error;
  };

  /**
   * Thrown when the numerics fail (non-convergence, NaN, inverted elements)
   * and the parameters say that the run must stop.
   */
  class NumericalFailure : public std::runtime_error
  {
  public:
    using std::runtime_error::runtime_error;
  };

  /// The order of the cells of the rebuilt mesh, which deal.II's DoFs follow.
  enum class CellOrder
  {
    alpha_shape, ///< as the alpha shape delivers them (CGAL's face order)
    particles    ///< by their lowest particle indices, then the next ones
  };

  enum class Discretisation
  {
    p1p1_pspg,  ///< equal-order P1-P1 with PSPG pressure stabilisation
    taylor_hood ///< P2-P1, inf-sup stable
  };

  enum class LinearSolverKind
  {
    direct,    ///< a sparse direct solver (Direct solver package)
    iterative, ///< GMRES with an ILU preconditioner (Trilinos Ifpack)
    block_amg  ///< FGMRES, block preconditioner with AMG (Trilinos ML)
  };

  /// Flow solver/Direct solver package.
  enum class DirectSolverPackage
  {
    amesos_klu,            ///< Trilinos Amesos KLU (LU with pivoting)
    amesos_mumps,          ///< Trilinos Amesos MUMPS
    eigen_sparse_lu,       ///< Eigen's supernodal LU
    eigen_ldlt,            ///< Eigen's simplicial LDL^T
    supernodal_ldlt,       ///< this code's supernodal LDL^T (sparse_ldlt.h)
    supernodal_ldlt_single ///< the same with a float factor, refined in double
  };

  /// The name of a package as the parameter file spells it.
  std::string
  package_name(DirectSolverPackage package);

  enum class FailurePolicy
  {
    cut_step, ///< halve the step and retry, down to the minimum step
    stop      ///< stop the run cleanly with a message
  };

  /**
   * All parameters of a run, parsed once from a ParameterHandler file. The
   * classes of the program hold it (or one of its parts) by const reference.
   * Every physical constant lives here; nothing physical is hard-coded.
   */
  struct Parameters
  {
    struct Scene
    {
      std::string type;         ///< which scene builds the initial particles
      double      block_width;  ///< material block width [m]
      double      block_height; ///< material block height [m]
      double      tank_width;   ///< distance between the side walls [m]
      double      tank_height;  ///< height of the side walls [m]
      unsigned int wall_layers; ///< rows of fixed particles per wall
      bool hexagonal_arrangement; ///< material on a triangular grid, not a square one
      double normalised_end_time; ///< t/tau_c, tau_c = sqrt(block height/g); 0: unused
      double door_speed;          ///< 0: door removed at t = 0; else lifted [m/s]
      double deposit_thickness;   ///< l_inf: the deposit must be this thick [m]
    } scene;

    struct Material
    {
      double      density;       ///< rho [kg/m^3]
      double      bulk_modulus;  ///< kappa [Pa]
      double      gravity;       ///< magnitude of g, pointing in -y [m/s^2]
      std::string rheology;      ///< name of the constitutive law
      double      newtonian_viscosity; ///< mu of the Newtonian law [Pa s]

      /// Drucker-Prager flow formulation: mu = (b2 + b1 p) / (3 eps_dot).
      double friction_b1; ///< b1 [-]
      double cohesion_b2; ///< b2 [Pa]

      /// Strain-rate dependent residual strength:
      /// b1(eps_dot) = mu_l + (mu_u - mu_l) / (1 + eps_dot_star / eps_dot)
      /// + beta(eps_s), beta = beta_star (eps_s/eps_s_star) exp(1 - eps_s/eps_s_star).
      double mu_lower;
      double mu_upper;
      double eps_dot_star;
      bool   dilatancy;
      double beta_star;
      double eps_s_star;

      /// mu(I) (Jop, Forterre, Pouliquen 2006).
      double mu_i_static;
      double mu_i_limit;
      double mu_i_i0;
      double grain_diameter;
      double grain_density;

      /// Bingham: mu = plastic viscosity + yield stress / shear rate.
      double bingham_viscosity;
      double bingham_yield_stress;

      /// How eps_dot -> 0 is regularised in the visco-plastic laws.
      std::string regularisation; ///< minimum strain rate | viscosity cap | Papanastasiou
      double      min_strain_rate;
      double      max_viscosity;
      double      papanastasiou_exponent;
    } material;

    struct Remeshing
    {
      double particle_spacing;  ///< h [m]
      double alpha;             ///< alpha-shape parameter (R_max = alpha h)
      unsigned int max_particles; ///< guard against a mistyped spacing
      /// R_max / h for a triangle of exposed particles only; 0: alpha
      double free_surface_alpha;
      double removal_distance;  ///< remove a particle closer than this * h
      /// [s] relaxation time of the volume correction (0: off)
      double volume_correction_time;
      bool   volume_correction_by_strain_rate; ///< else uniform
      double insertion_radius;  ///< insert where circumradius > this * h
      bool   drop_dry_wall_triangles; ///< see compute_alpha_shape()
      /// Remesh once a particle has moved this * h since the last remesh
      /// (0: every step); in between the mesh moves with the particles.
      double remesh_displacement;
      /// [s] Also remesh at the times k * this, steps shortened to land on
      /// them; the displacement 0 then means no other remesh (0: off)
      double remesh_interval;
      CellOrder cell_order; ///< the rebuilt mesh's cells, and so its DoFs
    } remeshing;

    struct TimeStepping
    {
      double        end_time;
      double        max_time_step;
      double        rest_time_step; ///< dt_max once the flow is at rest; 0: off
      double        rest_speed;     ///< [m/s] the flow is at rest below this
      /// At rest while at most ceil(this * material particles) particles are
      /// faster than rest_speed (0: none)
      double        rest_moving_fraction;
      double        min_time_step;
      unsigned int  max_steps; ///< 0: no limit
      double        courant_number;
      double        growth_factor; ///< dt <= this * the last accepted dt
      FailurePolicy on_failure;
    } time;

    struct FlowSolver
    {
      /// The LDL^T packages, which need a symmetric system.
      bool
      symmetric_package() const
      {
        return direct_solver_package == DirectSolverPackage::eigen_ldlt ||
               direct_solver_package == DirectSolverPackage::supernodal_ldlt ||
               direct_solver_package == DirectSolverPackage::supernodal_ldlt_single;
      }

      /// The packages reached through Trilinos Amesos.
      bool
      amesos_package() const
      {
        return direct_solver_package == DirectSolverPackage::amesos_klu ||
               direct_solver_package == DirectSolverPackage::amesos_mumps;
      }

      Discretisation   discretisation;
      bool             carry_edge_velocities; ///< Taylor-Hood v_n at edges
      double           pspg_viscous_constant;
      double           pspg_inertia_constant;
      double           pspg_time_scale; ///< [s] T in tau's rho/T; 0: the step dt
      bool             pspg_inertia_residual; ///< rho/dt (v - v_n) in R
      bool             lag_stabilisation; ///< tau_K from the step's first iterate
      bool             reassemble_viscous_only; ///< later iterations: see parameters.cc
      double           nonlinear_tolerance;
      double           nonlinear_velocity_scale; ///< [m/s] floor of the norm in the test
      unsigned int     max_nonlinear_iterations;
      bool             nonlinear_error_estimate; ///< also stop on q/(1-q) c_k <= tolerance
      bool             accept_at_iteration_limit; ///< else the step fails there
      bool             anderson_acceleration; ///< else plain Picard
      unsigned int     anderson_depth;        ///< iterates kept by Anderson
      bool             anderson_across_steps; ///< pairs kept from step to step
      double           newton_fraction; ///< share of d mu / d eps_dot in the matrix
      LinearSolverKind linear_solver;
      DirectSolverPackage direct_solver_package;
      bool             reuse_factorisation; ///< LDL^T packages: see parameters.cc
      bool             chord_stopping_test; ///< LDL^T packages: see parameters.cc
      double           linear_tolerance;
      double           linear_reduction; ///< block AMG: of the warm start's residual
      double           direct_backward_error; ///< LDL^T packages: refined to this
      bool             wide_vector_kernels; ///< float factor: AVX2 kernels if the CPU has them
      bool             short_vector_kernels; ///< float factor otherwise: four-float vector kernels
      unsigned int     max_refinement_steps;
      unsigned int     max_linear_iterations;
      unsigned int     ilu_fill;
    } solver;

    struct Output
    {
      std::string  directory;
      unsigned int vtu_interval; ///< 0: no ParaView output
      unsigned int print_interval;
      bool         overwrite;           ///< replace an earlier run's results
      unsigned int checkpoint_interval; ///< 0: no checkpoints
      bool         timing;       ///< write timing.csv with wall times per phase
    } output;

    /// A condition on a summary value, checked at the end of the run.
    struct Bound
    {
      std::string name;     ///< a summary.csv name, e.g. area_change_rel
      bool        absolute; ///< compare |value| (written abs(name))
      bool        at_most;  ///< <= (true) or >= (false)
      double      limit;
    };
    std::vector<Bound> checks;

    /// Stop when the mesh area differs from the initial one by more than
    /// this fraction (0: no check).
    double max_area_change;

    /// Every entry as used (file and overrides applied), in .prm syntax;
    /// a run writes it to parameters.prm in its output directory.
    std::string effective_parameters;

    /// Declare every entry with its default, pattern and documentation.
    static void declare(ParameterHandler &prm);

    /// Read the entries and check their consistency. Throws InputError.
    void parse(ParameterHandler &prm);
  };

  /**
   * Read a parameter file, then apply `Section/Subsection/Entry=value`
   * overrides in order (as given by --set on the command line), into a
   * Parameters object. Throws InputError with a one-line message on any
   * problem: missing file, syntax error, unknown entry, value out of range.
   */
  Parameters
  read_parameters(const std::string              &filename,
                  const std::vector<std::string> &overrides = {});

  /**
   * The same for a scene file followed by further files (presets such as
   * prm/presets/fast.prm): each sets only some entries, and a later file
   * overrides an earlier one. The overrides come last.
   */
  Parameters
  read_parameters(const std::vector<std::string> &filenames,
                  const std::vector<std::string> &overrides);

  /**
   * The entries of the sections Scene, Material and Remeshing that have
   * other values in `after` than in `before` (as text, and as numbers
   * where both are numbers), both in the syntax of
   * Parameters::effective_parameters, as "Section/Entry = new (was old)".
   * These define what is simulated, so a continued run must keep them;
   * the end time (Scene/Normalised end time), the measurement
   * (Scene/Deposit thickness), Remeshing/Maximum particles and the other
   * sections may change. An entry missing from `before` (an
   * older program version) is not compared.
   */
  std::vector<std::string>
  changed_scene_entries(const std::string &before, const std::string &after);
} // namespace PFEM

#endif
