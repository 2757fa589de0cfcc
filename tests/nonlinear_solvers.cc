// Picard and Anderson-accelerated Picard on a visco-plastic flow with a
// known answer: Bingham plane Poiseuille flow.
//
// A channel 0 < y < H driven by a body force f along x, plastic viscosity
// eta, yield stress tau_y. The shear stress f (H/2 - y) is below tau_y in the
// plug |y - H/2| < y0 = tau_y / f, which moves rigidly with
//   u_plug = f (H/2 - y0)^2 / (2 eta),
// and outside it u(s) = (f (a^2 - s^2)/2 - tau_y (a - s)) / eta, s = |y - a|,
// a = H/2. The exact profile is the Dirichlet data at the channel ends.
// Both iterations must reach the same solution (to 1e-5: Picard contracts
// slowly, so its error is well above its 1e-8 step tolerance), close to the
// exact one, and Anderson in fewer iterations. The other symmetric solver
// paths (Eigen_LDLT, and the reuse of a factor as a BiCGSTAB
// preconditioner) must reach the same solution, and so must the assembly of
// every term in every iteration instead of the viscous block alone, and
// the assembly on several threads (to the bit). A
// velocity scale far below the flow's (RMS 0.05) leaves the iteration
// unchanged; one far above it stops it earlier. The Newton term and the
// stopping test on the estimated error: see the end of main().

#include <deal.II/base/function.h>

#include <deal.II/grid/grid_generator.h>
#include <deal.II/grid/tria.h>

#include <deal.II/numerics/vector_tools.h>

#include <pfem/flow_solver.h>

#include <cmath>
#include <string>

#include "tests.h"

using namespace PFEM;

namespace
{
  constexpr int    dim          = 2;
  constexpr double height       = 1.;
  constexpr double length       = 2.;
  constexpr double force        = 1.;
  constexpr double viscosity    = 1.;
  constexpr double yield_stress = 0.1;

  double
  exact_velocity(const double y)
  {
    const double a = height / 2., s = std::abs(y - a), y0 = yield_stress / force;
    return s < y0 ? force * (a - y0) * (a - y0) / (2. * viscosity) :
                    (force * (a * a - s * s) / 2. - yield_stress * (a - s)) / viscosity;
  }

  class ExactVelocity : public Function<dim>
  {
  public:
    ExactVelocity()
      : Function<dim>(dim + 1)
    {}

    double
    value(const Point<dim> &x, const unsigned int component) const override
    {
      return component == 0 ? exact_velocity(x[1]) : 0.;
    }
  };

  struct Result
  {
    FlowSolveReport report;
    double          centre_velocity = 0.; ///< at (L/2, H/2)
    Vector<double>  solution;
  };

  constexpr DirectSolverPackage supernodal = DirectSolverPackage::supernodal_ldlt;
  constexpr DirectSolverPackage eigen_package = DirectSolverPackage::eigen_ldlt;

  Result
  solve_channel(const bool anderson,
                const DirectSolverPackage package                 = supernodal,
                const bool                reuse_factorisation     = false,
                const bool                reassemble_viscous_only = true,
                const double              velocity_scale          = 0.,
                const double              newton_fraction         = 0.,
                const double              min_strain_rate         = 1e-3,
                const LinearSolverKind    linear_solver           = LinearSolverKind::direct,
                const double              tolerance               = 1e-8,
                const bool                error_estimate          = false,
                const bool                cells_follow_space      = false)
  {
    Triangulation<dim> triangulation;
    GridGenerator::subdivided_hyper_rectangle_with_simplices(
      triangulation, {32, 16}, Point<dim>(0., 0.), Point<dim>(length, height));

    // Defaults: P1-P1 PSPG (symmetric), Anderson depth 5.
    Parameters::FlowSolver parameters   = PFEMTests::default_flow_solver_parameters();
    parameters.nonlinear_tolerance      = tolerance;
    parameters.nonlinear_error_estimate = error_estimate;
    parameters.max_nonlinear_iterations = 2000;
    parameters.anderson_acceleration    = anderson;
    parameters.direct_solver_package    = package;
    parameters.reuse_factorisation      = reuse_factorisation;
    parameters.reassemble_viscous_only  = reassemble_viscous_only;
    parameters.nonlinear_velocity_scale = velocity_scale;
    parameters.newton_fraction          = newton_fraction;
    parameters.linear_solver            = linear_solver;
    parameters.linear_tolerance         = 1e-12;

    Regularisation regularisation;
    regularisation.min_strain_rate = min_strain_rate;
    const BinghamRheology rheology(viscosity, yield_stress, regularisation);
    FlowSolver<dim>       solver(parameters, rheology);

    const Functions::ConstantFunction<dim> body_force(std::vector<double>{force, 0.});
    const ExactVelocity                    exact;
    FlowProblem<dim>                       problem;
    problem.density          = 1.;
    problem.time_step        = 0.;
    problem.body_force       = &body_force;
    problem.cells_follow_space = cells_follow_space;
    problem.make_constraints = [&](const DoFHandler<dim>     &dof_handler,
                                   AffineConstraints<double> &constraints) {
      VectorTools::interpolate_boundary_values(solver.get_mapping(),
                                               dof_handler,
                                               0,
                                               exact,
                                               constraints,
                                               dof_handler.get_fe().component_mask(
                                                 FEValuesExtractors::Vector(0)));
      // The pressure is fixed up to a constant: pin it at one vertex.
      std::vector<types::global_dof_index> dofs(dof_handler.get_fe().n_dofs_per_cell());
      const auto cell = dof_handler.begin_active();
      cell->get_dof_indices(dofs);
      constraints.add_line(dofs[dof_handler.get_fe().component_to_system_index(dim, 0)]);
    };

    solver.setup(triangulation, problem);
    solver.set_previous_state(std::vector<Tensor<1, dim>>(triangulation.n_vertices()),
                              std::vector<double>(triangulation.n_vertices(), 0.));
    Result result;
    result.report   = solver.solve();
    result.solution = solver.solution_vector();

    Vector<double> value(dim + 1);
    VectorTools::point_value(solver.get_mapping(),
                             solver.get_dof_handler(),
                             result.solution,
                             Point<dim>(length / 2., height / 2.),
                             value);
    result.centre_velocity = value[0];
    return result;
  }
} // namespace



int
main(int argc, char **argv)
{
  Utilities::MPI::MPI_InitFinalize mpi(argc, argv, 1);
  PFEMTests::LogToOutput           log(4);

  const double u_plug = exact_velocity(height / 2.);
  deallog << "exact plug velocity = " << u_plug << std::endl;

  const Result picard   = solve_channel(false);
  const Result anderson = solve_channel(true);
  for (const auto &[name, r] : {std::pair{"Picard", &picard}, std::pair{"Anderson", &anderson}})
    deallog << name << ": converged " << PFEMTests::check(r->report.converged)
            << ", iterations " << r->report.nonlinear_iterations
            << ", centre velocity error "
            << std::abs(r->centre_velocity / u_plug - 1.) << std::endl;

  Vector<double> difference = picard.solution;
  difference -= anderson.solution;
  const double relative_difference = difference.l2_norm() / picard.solution.l2_norm();
  deallog << "centre velocity within 0.2% of the exact plug (both): "
          << PFEMTests::check(std::abs(picard.centre_velocity / u_plug - 1.) < 2e-3 &&
                              std::abs(anderson.centre_velocity / u_plug - 1.) < 2e-3)
          << std::endl;
  deallog << "Picard and Anderson solutions agree to 1e-5: "
          << PFEMTests::check(relative_difference < 1e-5) << std::endl;
  deallog << "Anderson needs at most half the Picard iterations: "
          << PFEMTests::check(2 * anderson.report.nonlinear_iterations <=
                              picard.report.nonlinear_iterations)
          << std::endl;

  // The other symmetric solver paths reach the same solution: Eigen's
  // simplicial LDLT, and the reuse of an earlier factor as a BiCGSTAB
  // preconditioner (with both factorisations).
  const auto relative_change = [&](const Result &r) {
    Vector<double> d = r.solution;
    d -= anderson.solution;
    return d.l2_norm() / anderson.solution.l2_norm();
  };
  const Result eigen_ldlt = solve_channel(true, eigen_package);
  const Result reuse      = solve_channel(true, supernodal, true);
  const Result reuse_eigen = solve_channel(true, eigen_package, true);
  deallog << "Eigen_LDLT and Supernodal_LDLT agree to 1e-8: "
          << PFEMTests::check(eigen_ldlt.report.converged && relative_change(eigen_ldlt) < 1e-8)
          << std::endl;
  deallog << "Reuse factorisation (both packages) agrees to 1e-6: "
          << PFEMTests::check(reuse.report.converged && reuse_eigen.report.converged &&
                              relative_change(reuse) < 1e-6 &&
                              relative_change(reuse_eigen) < 1e-6)
          << std::endl;

  // Reassembling every term (the stored fixed terms plus the viscous block
  // are the same system up to round-off): the same iterations and solution.
  const Result full_assembly = solve_channel(true, supernodal, false, false);
  deallog << "Full reassembly: same iterations, agrees to 1e-10: "
          << PFEMTests::check(full_assembly.report.nonlinear_iterations ==
                                anderson.report.nonlinear_iterations &&
                              relative_change(full_assembly) < 1e-10)
          << std::endl;

  // With the cells in an order that follows the space, the assembly runs on
  // the pool's threads (on a machine with several cores), each adding the
  // cells of its rows to those rows in the serial order: the same bits.
  const Result threaded = solve_channel(
    true, supernodal, false, true, 0., 0., 1e-3, LinearSolverKind::direct, 1e-8, false, true);
  Vector<double> threaded_difference = threaded.solution;
  threaded_difference -= anderson.solution;
  deallog << "Assembly on the threads: same iterations, the same solution to the bit: "
          << PFEMTests::check(threaded.report.nonlinear_iterations ==
                                anderson.report.nonlinear_iterations &&
                              threaded_difference.linfty_norm() == 0.)
          << std::endl;

  // The floor of the velocity norm in the stopping test.
  const Result small_scale = solve_channel(true, supernodal, false, true, 1e-6);
  const Result large_scale = solve_channel(true, supernodal, false, true, 100.);
  deallog << "Velocity scale 1e-6 m/s: same iterations: "
          << PFEMTests::check(small_scale.report.nonlinear_iterations ==
                              anderson.report.nonlinear_iterations)
          << std::endl;
  deallog << "Velocity scale 100 m/s: converged in fewer iterations: "
          << PFEMTests::check(large_scale.report.converged &&
                              large_scale.report.nonlinear_iterations <
                                anderson.report.nonlinear_iterations)
          << std::endl;

  // The Newton term (Flow solver/Newton fraction kappa). Where the law is
  // smooth on the scale of the flow (eps_min = 0.1), full Newton (kappa = 1)
  // converges quadratically: at most half the Picard iterations. At the
  // scenes' eps_min = 1e-3 full Newton cycles, and kappa = 0.5 still saves
  // Picard iterations. Every run reaches the Picard solution.
  const Result smooth_picard = solve_channel(false, supernodal, false, true, 0., 0., 0.1);
  const Result smooth_newton = solve_channel(false, supernodal, false, true, 0., 1., 0.1);
  const Result damped_newton = solve_channel(false, supernodal, false, true, 0., 0.5);
  const auto   distance      = [](const Result &a, const Result &b) {
    Vector<double> d = a.solution;
    d -= b.solution;
    return d.l2_norm() / b.solution.l2_norm();
  };
  deallog << "eps_min = 0.1: Picard " << smooth_picard.report.nonlinear_iterations
          << ", Newton " << smooth_newton.report.nonlinear_iterations << " iterations" << std::endl;
  deallog << "eps_min = 0.1: Newton converged in at most half the Picard iterations, "
          << "agrees to 1e-6: "
          << PFEMTests::check(smooth_newton.report.converged && smooth_picard.report.converged &&
                              2 * smooth_newton.report.nonlinear_iterations <=
                                smooth_picard.report.nonlinear_iterations &&
                              distance(smooth_newton, smooth_picard) < 1e-6)
          << std::endl;
  deallog << "eps_min = 1e-3: kappa = 0.5, " << damped_newton.report.nonlinear_iterations
          << " iterations" << std::endl;
  deallog << "eps_min = 1e-3: kappa = 0.5 converged in fewer iterations than Picard, "
          << "agrees to 1e-5: "
          << PFEMTests::check(damped_newton.report.converged &&
                              damped_newton.report.nonlinear_iterations <
                                picard.report.nonlinear_iterations &&
                              distance(damped_newton, picard) < 1e-5)
          << std::endl;

  // The iterative block AMG solver, to a tight tolerance, gives the direct
  // solver's Picard iterates.
  const Result amg = solve_channel(true, supernodal, false, true, 0., 0., 1e-3,
                                   LinearSolverKind::block_amg);
  deallog << "block AMG: " << amg.report.nonlinear_iterations << " iterations, "
          << "within 2 of the direct solver's, agrees to 1e-6: "
          << PFEMTests::check(amg.report.converged &&
                              amg.report.nonlinear_iterations <=
                                anderson.report.nonlinear_iterations + 2 &&
                              relative_change(amg) < 1e-6)
          << std::endl;

  // The stopping test on the error estimated from the contraction (Flow
  // solver/Nonlinear error estimate), at a tolerance of 1e-5. On the smooth
  // law (eps_min = 0.1) Picard contracts fast: the estimate stops it one
  // iteration earlier, and the iterate it accepts is within 5 tolerances of
  // the limit (the 1e-8 solution above; the distance includes the
  // pressure). On the scenes' eps_min = 1e-3 Picard contracts slowly
  // (q > 1/2): the plain test stops first, at the same iterate.
  const auto at_tolerance = [](const double min_strain_rate, const bool error_estimate) {
    return solve_channel(false, supernodal, false, true, 0., 0., min_strain_rate,
                         LinearSolverKind::direct, 1e-5, error_estimate);
  };
  for (const double min_strain_rate : {0.1, 1e-3})
    {
      const bool    smooth    = min_strain_rate == 0.1;
      const Result  plain     = at_tolerance(min_strain_rate, false);
      const Result  estimated = at_tolerance(min_strain_rate, true);
      const Result &limit     = smooth ? smooth_picard : picard;
      deallog << "eps_min = " << min_strain_rate << ", Picard to 1e-5: "
              << plain.report.nonlinear_iterations << " iterations, with the error estimate "
              << estimated.report.nonlinear_iterations << "; distance to the limit "
              << distance(plain, limit) << " and " << distance(estimated, limit) << std::endl;
      deallog << "eps_min = " << min_strain_rate << ", with the error estimate: converged, "
              << (smooth ? "in fewer iterations, within 5e-5 of the limit: " :
                           "in the same iterations: ")
              << PFEMTests::check(
                   estimated.report.converged &&
                   (smooth ? estimated.report.nonlinear_iterations <
                                 plain.report.nonlinear_iterations &&
                               distance(estimated, limit) < 5e-5 :
                             estimated.report.nonlinear_iterations ==
                               plain.report.nonlinear_iterations))
              << std::endl;
    }
}
