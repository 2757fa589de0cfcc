// The flow solver against two known solutions.
//
// 1. Steady Stokes (dt = 0, mu = 1) with the manufactured solution
//      u = (1, 1/2) + curl psi, psi = sin^2(pi x) sin^2(pi y),
//      p = cos(pi x) cos(pi y)
//    on the unit square: L2 and H1 errors and their rates under refinement,
//    for P1-P1 PSPG and Taylor-Hood P2-P1.
// 2. Water in an open tank (dt > 0, rho = 1000, kappa = 2.2e9): at rest
//    with hydrostatic pressure it must stay so exactly; starting from p = 0
//    it compresses under its weight as the 1D analysis predicts.
// 3. The solver's own sparsity pattern for Dirichlet constraints is the one
//    DoFTools::make_sparsity_pattern() gives, for both elements.

#include <deal.II/base/function.h>
#include <deal.II/base/quadrature_lib.h>

#include <deal.II/dofs/dof_handler.h>
#include <deal.II/dofs/dof_tools.h>

#include <deal.II/fe/fe_simplex_p.h>
#include <deal.II/fe/fe_system.h>

#include <deal.II/fe/fe_values_extractors.h>

#include <deal.II/grid/grid_generator.h>
#include <deal.II/grid/tria.h>

#include <deal.II/lac/dynamic_sparsity_pattern.h>

#include <deal.II/numerics/vector_tools.h>

#include <pfem/flow_solver.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <sstream>

#include "tests.h"

using namespace PFEM;

namespace
{
  constexpr int                    dim = 2;
  const double                     pi  = numbers::PI;
  const FEValuesExtractors::Vector velocity(0);
  const FEValuesExtractors::Scalar pressure(dim);

  Parameters::FlowSolver
  solver_parameters(const Discretisation discretisation)
  {
    Parameters::FlowSolver parameters   = PFEMTests::default_flow_solver_parameters();
    parameters.discretisation           = discretisation;
    parameters.pspg_inertia_residual    = true;
    parameters.nonlinear_tolerance      = 1e-8;
    parameters.max_nonlinear_iterations = 20;
    parameters.anderson_acceleration    = false;
    parameters.direct_solver_package    = DirectSolverPackage::amesos_klu;
    return parameters;
  }



  const char *
  name(const Discretisation discretisation)
  {
    return discretisation == Discretisation::p1p1_pspg ? "P1-P1 PSPG" :
                                                         "Taylor-Hood P2-P1";
  }



  /// (u_x, u_y, p) of the manufactured solution. The uniform flow (1, 1/2)
  /// added to curl psi makes the Dirichlet data inhomogeneous.
  class ExactSolution : public Function<dim>
  {
  public:
    ExactSolution()
      : Function<dim>(dim + 1)
    {}

    double
    value(const Point<dim> &x, const unsigned int component) const override
    {
      const double sx = std::sin(pi * x[0]), sy = std::sin(pi * x[1]);
      switch (component)
        {
          case 0:
            return 1. + pi * sx * sx * std::sin(2 * pi * x[1]);
          case 1:
            return 0.5 - pi * std::sin(2 * pi * x[0]) * sy * sy;
          default:
            return std::cos(pi * x[0]) * std::cos(pi * x[1]);
        }
    }

    Tensor<1, dim>
    gradient(const Point<dim> &x, const unsigned int component) const override
    {
      const double sx = std::sin(pi * x[0]), sy = std::sin(pi * x[1]);
      const double s2x = std::sin(2 * pi * x[0]), s2y = std::sin(2 * pi * x[1]);
      const double c2x = std::cos(2 * pi * x[0]), c2y = std::cos(2 * pi * x[1]);
      Tensor<1, dim> g;
      switch (component)
        {
          case 0:
            g[0] = pi * pi * s2x * s2y;
            g[1] = 2 * pi * pi * sx * sx * c2y;
            break;
          case 1:
            g[0] = -2 * pi * pi * c2x * sy * sy;
            g[1] = -pi * pi * s2x * s2y;
            break;
          default:
            g[0] = -pi * sx * std::cos(pi * x[1]);
            g[1] = -pi * std::cos(pi * x[0]) * sy;
        }
      return g;
    }
  };



  /// f = -div(2 d(u)) + grad p = -laplace u + grad p (u is divergence free).
  class ManufacturedForce : public Function<dim>
  {
  public:
    ManufacturedForce()
      : Function<dim>(dim)
    {}

    double
    value(const Point<dim> &x, const unsigned int component) const override
    {
      const double sx = std::sin(pi * x[0]), sy = std::sin(pi * x[1]);
      const double p3 = 2 * pi * pi * pi;
      if (component == 0)
        return -p3 * std::sin(2 * pi * x[1]) * (1 - 4 * sx * sx) -
               pi * sx * std::cos(pi * x[1]);
      return p3 * std::sin(2 * pi * x[0]) * (1 - 4 * sy * sy) -
             pi * std::cos(pi * x[0]) * sy;
    }
  };



  struct Errors
  {
    double velocity_l2;
    double velocity_h1;
    double pressure_l2;
  };



  double
  error_norm(const FlowSolver<dim>              &solver,
             const Vector<double>               &solution,
             const Function<dim>                &exact,
             const ComponentSelectFunction<dim> &weight,
             const VectorTools::NormType         norm)
  {
    const DoFHandler<dim> &dof_handler = solver.get_dof_handler();
    Vector<double>         cell_errors(
      dof_handler.get_triangulation().n_active_cells());
    VectorTools::integrate_difference(solver.get_mapping(),
                                      dof_handler,
                                      solution,
                                      exact,
                                      cell_errors,
                                      QGaussSimplex<dim>(4),
                                      norm,
                                      &weight);
    return VectorTools::compute_global_error(dof_handler.get_triangulation(),
                                             cell_errors,
                                             norm);
  }



  /// Pin the pressure DoF at the origin to zero (the mean is removed later).
  void
  pin_pressure_at_origin(const DoFHandler<dim>     &dof_handler,
                         AffineConstraints<double> &constraints)
  {
    const FiniteElement<dim>            &fe = dof_handler.get_fe();
    std::vector<types::global_dof_index> dof_indices(fe.n_dofs_per_cell());
    for (const auto &cell : dof_handler.active_cell_iterators())
      for (const unsigned int v : cell->vertex_indices())
        if (cell->vertex(v).norm() < 1e-12)
          {
            cell->get_dof_indices(dof_indices);
            constraints.add_line(
              dof_indices[fe.component_to_system_index(dim, v)]);
            return;
          }
  }



  void
  subtract_pressure_mean(const FlowSolver<dim> &solver,
                         Vector<double>        &solution)
  {
    const DoFHandler<dim> &dof_handler = solver.get_dof_handler();
    const double           mean        = VectorTools::compute_mean_value(
      solver.get_mapping(), dof_handler, QGaussSimplex<dim>(4), solution, dim);
    const IndexSet pressure_dofs =
      DoFTools::extract_dofs(dof_handler,
                             dof_handler.get_fe().component_mask(pressure));
    for (const auto i : pressure_dofs)
      solution[i] -= mean;
  }



  Errors
  manufactured_errors(const Discretisation discretisation,
                      const unsigned int   subdivisions,
                      unsigned int        &n_dofs)
  {
    Triangulation<dim> triangulation;
    GridGenerator::subdivided_hyper_cube_with_simplices(triangulation,
                                                        subdivisions);

    const Parameters::FlowSolver parameters = solver_parameters(discretisation);
    const NewtonianRheology      rheology(1.);
    FlowSolver<dim>              solver(parameters, rheology);

    const ExactSolution     exact;
    const ManufacturedForce force;
    FlowProblem<dim>        problem;
    problem.density          = 1.;
    problem.time_step        = 0.;
    problem.body_force       = &force;
    problem.make_constraints = [&](const DoFHandler<dim>     &dof_handler,
                                   AffineConstraints<double> &constraints) {
      VectorTools::interpolate_boundary_values(
        solver.get_mapping(),
        dof_handler,
        0,
        exact,
        constraints,
        dof_handler.get_fe().component_mask(velocity));
      pin_pressure_at_origin(dof_handler, constraints);
    };

    solver.setup(triangulation, problem);
    const FlowSolveReport report = solver.solve();
    if (!report.converged || report.nonlinear_iterations != 1)
      deallog << "solve failed: " << report.failure << std::endl;
    n_dofs = solver.n_dofs();

    Vector<double> solution = solver.solution_vector();
    subtract_pressure_mean(solver, solution);

    const ComponentSelectFunction<dim> velocity_weight(std::make_pair(0, dim),
                                                       dim + 1);
    const ComponentSelectFunction<dim> pressure_weight(dim, dim + 1);
    return {error_norm(
              solver, solution, exact, velocity_weight, VectorTools::L2_norm),
            error_norm(solver,
                       solution,
                       exact,
                       velocity_weight,
                       VectorTools::H1_seminorm),
            error_norm(
              solver, solution, exact, pressure_weight, VectorTools::L2_norm)};
  }



  /// Print errors and rates; check the rates of the finest pair.
  void
  convergence_study(const Discretisation discretisation,
                    const Errors        &minimum_rates)
  {
    deallog << name(discretisation) << ", steady Stokes, mu = 1" << std::endl;
    deallog
      << "    n   dofs   |u-uh|_L2  rate  |u-uh|_H1  rate  |p-ph|_L2  rate"
      << std::endl;

    Errors       previous{}, rates{};
    unsigned int n = 4;
    for (unsigned int level = 0; level < 5; ++level, n *= 2)
      {
        unsigned int n_dofs = 0;
        const Errors e      = manufactured_errors(discretisation, n, n_dofs);

        std::ostringstream line;
        line << std::setw(5) << n << std::setw(7) << n_dofs << std::scientific
             << std::setprecision(2);
        const auto column =
          [&](const double error, const double coarse, double &rate) {
            line << std::setw(11) << error;
            if (level == 0)
              line << "      ";
            else
              {
                rate = std::log2(coarse / error);
                line << std::fixed << std::setprecision(2) << std::setw(6)
                     << rate << std::scientific;
              }
          };
        column(e.velocity_l2, previous.velocity_l2, rates.velocity_l2);
        column(e.velocity_h1, previous.velocity_h1, rates.velocity_h1);
        column(e.pressure_l2, previous.pressure_l2, rates.pressure_l2);
        deallog << line.str() << std::endl;
        previous = e;
      }

    deallog << std::fixed << std::setprecision(1);
    deallog << "velocity L2 rate >= " << minimum_rates.velocity_l2 << ": "
            << PFEMTests::check(rates.velocity_l2 >= minimum_rates.velocity_l2)
            << std::endl;
    deallog << "velocity H1 rate >= " << minimum_rates.velocity_h1 << ": "
            << PFEMTests::check(rates.velocity_h1 >= minimum_rates.velocity_h1)
            << std::endl;
    deallog << "pressure L2 rate >= " << minimum_rates.pressure_l2 << ": "
            << PFEMTests::check(rates.pressure_l2 >= minimum_rates.pressure_l2)
            << std::endl
            << std::endl;
    deallog << std::defaultfloat << std::setprecision(6);
  }



  /// Boundary id 1 on the top (y = 1), 0 on the bottom and the side walls.
  void
  mark_top_boundary(Triangulation<dim> &triangulation)
  {
    for (const auto &cell : triangulation.active_cell_iterators())
      for (const auto &face : cell->face_iterators())
        if (face->at_boundary() && std::abs(face->center()[1] - 1.) < 1e-12)
          face->set_boundary_id(1);
  }



  /// Vertex values after one step of water in a tank with an open top.
  struct StillWater
  {
    std::vector<Point<dim>>     vertices;
    std::vector<Tensor<1, dim>> velocity;
    std::vector<double>         pressure;
  };

  constexpr double density = 1000., gravity = 9.81, time_step = 1e-3;

  double
  hydrostatic_pressure(const Point<dim> &x)
  {
    return density * gravity * (1. - x[1]);
  }



  /// One step dt from v_n = 0 and p_n hydrostatic or zero. Walls (no-slip)
  /// on the bottom and the sides, traction-free top.
  StillWater
  still_water_step(const Discretisation discretisation,
                   const double         bulk_modulus,
                   const bool           hydrostatic_start)
  {
    const double viscosity = 1e-3;

    Triangulation<dim> triangulation;
    GridGenerator::subdivided_hyper_cube_with_simplices(triangulation, 8);
    mark_top_boundary(triangulation);

    const Parameters::FlowSolver parameters = solver_parameters(discretisation);
    const NewtonianRheology      rheology(viscosity);
    FlowSolver<dim>              solver(parameters, rheology);

    const Functions::ConstantFunction<dim> weight(
      std::vector<double>{0., -density * gravity});
    FlowProblem<dim> problem;
    problem.density          = density;
    problem.bulk_modulus     = bulk_modulus;
    problem.time_step        = time_step;
    problem.body_force       = &weight;
    problem.make_constraints = [&](const DoFHandler<dim>     &dof_handler,
                                   AffineConstraints<double> &constraints) {
      VectorTools::interpolate_boundary_values(
        solver.get_mapping(),
        dof_handler,
        0,
        Functions::ZeroFunction<dim>(dim + 1),
        constraints,
        dof_handler.get_fe().component_mask(velocity));
    };
    solver.setup(triangulation, problem);

    StillWater state;
    state.vertices = triangulation.get_vertices();
    state.velocity.resize(state.vertices.size());
    state.pressure.resize(state.vertices.size(), 0.);
    if (hydrostatic_start)
      for (unsigned int v = 0; v < state.vertices.size(); ++v)
        state.pressure[v] = hydrostatic_pressure(state.vertices[v]);
    solver.set_previous_state(state.velocity, state.pressure);

    const FlowSolveReport report = solver.solve();
    if (!report.converged)
      deallog << "solve failed: " << report.failure << std::endl;
    solver.extract_vertex_values(state.velocity, state.pressure);

    Vector<float> cell_strain_rate, cell_viscosity;
    Vector<float> cell_friction;
    solver.cell_rheology_fields(cell_strain_rate, cell_viscosity, cell_friction);
    if (std::abs(cell_viscosity.linfty_norm() - viscosity) > 1e-6 * viscosity)
      deallog << "wrong cell viscosity " << cell_viscosity.linfty_norm()
              << std::endl;
    return state;
  }



  double
  max_velocity(const StillWater &state)
  {
    double max = 0.;
    for (const auto &v : state.velocity)
      max = std::max(max, v.norm());
    return max;
  }



  /// max |p - rho g (1 - y)| / (rho g) over the vertices.
  double
  max_hydrostatic_error(const StillWater &state)
  {
    double max = 0.;
    for (unsigned int v = 0; v < state.vertices.size(); ++v)
      max = std::max(max,
                     std::abs(state.pressure[v] -
                              hydrostatic_pressure(state.vertices[v])));
    return max / (density * gravity);
  }



  unsigned int
  vertex_at(const StillWater &state, const Point<dim> &x)
  {
    for (unsigned int v = 0; v < state.vertices.size(); ++v)
      if (state.vertices[v].distance(x) < 1e-12)
        return v;
    AssertThrow(false, ExcMessage("no vertex there"));
    return 0;
  }



  void
  still_water(const Discretisation discretisation)
  {
    deallog << name(discretisation)
            << ", water in an open tank: one step dt = 1e-3 from v_n = 0"
            << std::endl;

    // Hydrostatic p_n, or an incompressible fluid: the still state is an
    // exact discrete solution (PSPG includes f in its residual).
    for (const bool compressible : {true, false})
      {
        const StillWater state =
          compressible ?
            still_water_step(discretisation, 2.2e9, true) :
            still_water_step(discretisation,
                             std::numeric_limits<double>::infinity(),
                             false);
        deallog << (compressible ? "kappa = 2.2e9, p_n hydrostatic" :
                                   "kappa = inf,   p_n = 0        ")
                << ": max |v| < 1e-12 m/s: "
                << PFEMTests::check(max_velocity(state) < 1e-12)
                << ", max |p - rho g (1-y)| < 1e-12 rho g: "
                << PFEMTests::check(max_hydrostatic_error(state) < 1e-12)
                << std::endl;
      }

    // From p_n = 0 the weight compresses the water during the step. Away
    // from the side walls this is the 1D problem p'' = k^2 p, k^2 =
    // rho/(kappa dt^2), p(1) = 0, p'(0) = -rho g:
    //   p(0) = rho g tanh(k)/k,  v_y(1) = -g dt (1 - 1/cosh(k)).
    // (With free-slip sides both discretisations converge to these values;
    // with no-slip walls the largest |v| sits next to the top corners.)
    const double     k = std::sqrt(density / (2.2e9 * time_step * time_step));
    const double     p_1d  = density * gravity * std::tanh(k) / k;
    const double     v_1d  = -gravity * time_step * (1. - 1. / std::cosh(k));
    const StillWater state = still_water_step(discretisation, 2.2e9, false);
    const double     v_top =
      state.velocity[vertex_at(state, Point<dim>(0.5, 1.))][1];
    const double p_bottom =
      state.pressure[vertex_at(state, Point<dim>(0.5, 0.))];
    deallog << std::scientific << std::setprecision(2)
            << "kappa = 2.2e9, p_n = 0        : max |v| = "
            << max_velocity(state) << " m/s, max |p - rho g (1-y)|/(rho g) = "
            << max_hydrostatic_error(state) << std::endl
            << "  v_y(0.5, 1) = " << v_top << " m/s (1D: " << v_1d
            << "), p(0.5, 0) = " << p_bottom << " Pa (1D: " << p_1d << ")"
            << std::endl;
    deallog << "  v_y(0.5, 1) within 5% of 1D: "
            << PFEMTests::check(std::abs(v_top / v_1d - 1.) < 0.05)
            << ", p(0.5, 0) within 1% of 1D: "
            << PFEMTests::check(std::abs(p_bottom / p_1d - 1.) < 0.01)
            << std::endl
            << std::endl;
    deallog << std::defaultfloat << std::setprecision(6);
  }

  // 3. A 6 x 6 square of triangles, the velocity fixed on its left and
  // bottom sides (boundary ids 0 and 2), the pressure free.
  void
  sparsity_pattern(const Discretisation discretisation)
  {
    Triangulation<dim> triangulation;
    GridGenerator::subdivided_hyper_cube_with_simplices(triangulation, 6);
    for (const auto &face : triangulation.active_face_iterators())
      if (face->at_boundary())
        face->set_boundary_id(face->center()[0] < 1e-12 ? 0 : face->center()[1] < 1e-12 ? 2 : 1);
    const unsigned int  degree = discretisation == Discretisation::p1p1_pspg ? 1 : 2;
    const FESystem<dim> fe(FE_SimplexP<dim>(degree), dim, FE_SimplexP<dim>(1), 1);
    DoFHandler<dim>     dof_handler(triangulation);
    dof_handler.distribute_dofs(fe);

    AffineConstraints<double>           constraints;
    const Functions::ConstantFunction<dim> wall_velocity(0.5, dim + 1);
    for (const types::boundary_id b : {0, 2})
      VectorTools::interpolate_boundary_values(
        MappingFE<dim>(FE_SimplexP<dim>(1)), dof_handler, b, wall_velocity, constraints,
        fe.component_mask(velocity));
    constraints.close();

    DynamicSparsityPattern reference(dof_handler.n_dofs());
    DoFTools::make_sparsity_pattern(dof_handler, reference, constraints, false);
    const CompressedRows rows = dirichlet_sparsity_pattern(dof_handler, constraints);

    bool equal = rows.row_start.size() == dof_handler.n_dofs() + 1;
    bool equal_rows_equal = true;
    for (unsigned int r = 0; equal && r < dof_handler.n_dofs(); ++r)
      {
        const std::vector<int> row(rows.column.begin() + rows.row_start[r],
                                   rows.column.begin() + rows.row_start[r + 1]);
        std::vector<int>       expected;
        for (auto entry = reference.begin(r); entry != reference.end(r); ++entry)
          expected.push_back(entry->column());
        equal = row == expected;
        const int first = rows.first_equal_row[r];
        equal_rows_equal = equal_rows_equal && first <= int(r) &&
                           std::equal(row.begin(), row.end(),
                                      rows.column.begin() + rows.row_start[first],
                                      rows.column.begin() + rows.row_start[first + 1]);
      }
    deallog << name(discretisation) << ": sparsity pattern, " << dof_handler.n_dofs()
            << " DoFs (" << constraints.n_constraints() << " constrained), "
            << rows.column.size() << " entries; the same as DoFTools': "
            << PFEMTests::check(equal && rows.column.size() == reference.n_nonzero_elements())
            << "; rows marked equal are: " << PFEMTests::check(equal_rows_equal) << std::endl;
  }
} // namespace



int
main(int argc, char **argv)
{
  Utilities::MPI::MPI_InitFinalize mpi(argc, argv, 1);
  PFEMTests::LogToOutput           log;

  convergence_study(Discretisation::p1p1_pspg, {1.8, 0.9, 1.0});
  convergence_study(Discretisation::taylor_hood, {2.8, 1.8, 1.8});

  still_water(Discretisation::p1p1_pspg);
  still_water(Discretisation::taylor_hood);

  sparsity_pattern(Discretisation::p1p1_pspg);
  sparsity_pattern(Discretisation::taylor_hood);
}
