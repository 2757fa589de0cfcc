#include <deal.II/base/exceptions.h>

#include <pfem/parameters.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <map>
#include <set>
#include <sstream>

namespace PFEM
{
  namespace
  {
    /// Flow solver/Direct solver package: the names and what they select.
    const std::vector<std::pair<std::string, DirectSolverPackage>> direct_solver_packages = {
      {"Amesos_Klu", DirectSolverPackage::amesos_klu},
      {"Amesos_Mumps", DirectSolverPackage::amesos_mumps},
      {"Eigen_SparseLU", DirectSolverPackage::eigen_sparse_lu},
      {"Eigen_LDLT", DirectSolverPackage::eigen_ldlt},
      {"Supernodal_LDLT", DirectSolverPackage::supernodal_ldlt},
      {"Supernodal_LDLT_single", DirectSolverPackage::supernodal_ldlt_single}};

    /// The package names as a Patterns::Selection.
    std::string
    direct_solver_package_names()
    {
      std::string names;
      for (const auto &[name, package] : direct_solver_packages)
        names += (names.empty() ? "" : "|") + name;
      return names;
    }

    DirectSolverPackage
    direct_solver_package_named(const std::string &name)
    {
      for (const auto &[package_name, package] : direct_solver_packages)
        if (package_name == name)
          return package;
      throw InputError("Flow solver/Direct solver package = " + name +
                       " is not allowed: must be one of " + direct_solver_package_names());
    }

    /// A number as the messages print it.
    std::string
    number_text(const double value)
    {
      std::ostringstream text;
      text << value;
      return text.str();
    }

    /// Throw an InputError unless `value` satisfies `condition`.
    void
    require(const bool         condition,
            const std::string &entry,
            const double       value,
            const std::string &allowed)
    {
      if (!condition)
        {
          std::ostringstream message;
          message << entry << " = " << value << " is not allowed: " << allowed;
          throw InputError(message.str());
        }
    }

    /// Throw an InputError if the scene's grid of spacing h would hold more
    /// than Remeshing/Maximum particles (counted in floating point, before
    /// any integer count of the scene could overflow).
    void
    require_affordable_spacing(const Parameters::Scene     &scene,
                               const Parameters::Remeshing &remeshing)
    {
      const double h        = remeshing.particle_spacing;
      const double material = std::round(scene.block_width / h) * std::round(scene.block_height / h);
      const double walls    = scene.wall_layers * (std::round(scene.tank_width / h) +
                                                2. * std::round(scene.tank_height / h));
      const double limit    = remeshing.max_particles;
      if (material + walls > limit)
        {
          // The h at which area / h^2 + wall length / h reaches the limit.
          const double area   = scene.block_width * scene.block_height;
          const double length = scene.wall_layers * (scene.tank_width + 2. * scene.tank_height);
          const double finest =
            (length + std::sqrt(length * length + 4. * area * limit)) / (2. * limit);
          std::ostringstream allowed;
          allowed << std::setprecision(2) << "the scene would have about " << material + walls
                  << " particles (a block of Scene/Block width x Scene/Block height = " << area
                  << " m^2 and " << length
                  << " m of wall rows along Scene/Tank width and Scene/Tank height), more than Remeshing/Maximum particles = " << remeshing.max_particles;
          if (std::isfinite(finest))
            allowed << "; must be at least about " << finest
                    << " m (or raise Remeshing/Maximum particles)";
          else
            allowed << "; no spacing makes a scene this large affordable";
          require(false, "Remeshing/Particle spacing", h, allowed.str());
        }
    }

    /// deal.II's exception text folded into one line.
    std::string
    one_line(const ExceptionBase &exception)
    {
      std::ostringstream info;
      exception.print_info(info);
      std::string text = info.str();
      for (char &c : text)
        if (c == '\n' || c == '\t')
          c = ' ';
      std::string folded;
      for (const char c : text)
        if (!(c == ' ' && (folded.empty() || folded.back() == ' ')))
          folded += c;
      while (!folded.empty() && folded.back() == ' ')
        folded.pop_back();
      return folded;
    }

    std::string
    trim(const std::string &text)
    {
      const auto first = text.find_first_not_of(" \t");
      const auto last  = text.find_last_not_of(" \t");
      return first == std::string::npos ? "" : text.substr(first, last - first + 1);
    }

    /// Parse "name <= number; abs(name) >= number; ...".
    std::vector<Parameters::Bound>
    parse_bounds(const std::string &text)
    {
      std::vector<Parameters::Bound> bounds;
      std::istringstream             items(text);
      std::string                    item;
      while (std::getline(items, item, ';'))
        {
          if (trim(item).empty())
            continue;
          const auto at_most  = item.find("<=");
          const auto at_least = item.find(">=");
          const auto op       = std::min(at_most, at_least);
          Parameters::Bound bound;
          bound.name    = trim(item.substr(0, op));
          bound.at_most = (op == at_most);
          bound.absolute =
            bound.name.size() > 5 && bound.name.rfind("abs(", 0) == 0 && bound.name.back() == ')';
          if (bound.absolute)
            bound.name = trim(bound.name.substr(4, bound.name.size() - 5));
          std::size_t used = 0;
          try
            {
              const std::string number = trim(item.substr(op + 2));
              bound.limit              = std::stod(number, &used);
              if (used != number.size())
                throw std::invalid_argument(number);
            }
          catch (const std::exception &)
            {
              used = 0;
            }
          if (op == std::string::npos || bound.name.empty() || used == 0)
            throw InputError("Checks/Bounds: cannot read '" + trim(item) +
                             "'; allowed: 'name <= number' or 'abs(name) >= number'");
          bounds.push_back(bound);
        }
      return bounds;
    }


    /// Scene: which initial particles, the tank, the end time, the measures.
    void
    declare_scene(ParameterHandler &prm)
    {
      prm.enter_subsection("Scene");
      prm.declare_entry("Type",
                        "tank",
                        Patterns::Selection("tank"),
                        "The scene that creates the initial particles. "
                        "'tank': a rectangular block of material against the "
                        "left wall of an open tank (dam break, still water).");
      prm.declare_entry("Block width",
                        "0.05715",
                        Patterns::Double(0.),
                        "Width of the material block [m], from the left wall.");
      prm.declare_entry("Block height",
                        "0.1143",
                        Patterns::Double(0.),
                        "Height of the material block [m], from the bottom.");
      prm.declare_entry("Tank width",
                        "0.2286",
                        Patterns::Double(0.),
                        "Distance between the left and right walls [m].");
      prm.declare_entry("Tank height",
                        "0.2286",
                        Patterns::Double(0.),
                        "Height of the side walls [m].");
      prm.declare_entry("Particle arrangement",
                        "square",
                        Patterns::Selection("square|hexagonal"),
                        "The initial grid of the material particles. square: "
                        "rows and columns Remeshing/Particle spacing h apart, "
                        "whose squares have four points on one circle, so "
                        "that round-off decides each square's Delaunay "
                        "diagonal once the particles creep. hexagonal: "
                        "equilateral triangles of side h sqrt(2/sqrt(3)) = "
                        "1.075 h (one particle per h^2), every other row "
                        "shifted by half a side and one particle longer, "
                        "stretched a little to fit the block: each triangle "
                        "is Delaunay by a margin. Wall particles stay on the "
                        "square grid. See doc/results.md, \"The hexagonal "
                        "arrangement\".");
      prm.declare_entry("Wall layers",
                        "2",
                        Patterns::Integer(1, 10),
                        "Rows of fixed wall particles on each wall.");
      prm.declare_entry("Normalised end time",
                        "0",
                        Patterns::Double(0.),
                        "If > 0, the run ends at t = this * tau_c with "
                        "tau_c = sqrt(Block height / g) (column collapse: "
                        "4), instead of Time stepping/End time.");
      prm.declare_entry("Door speed",
                        "0",
                        Patterns::Double(0.),
                        "0: the block is released at t = 0 (the door "
                        "vanishes). > 0: a door of wall particles at the "
                        "block's right side is lifted at this speed [m/s] "
                        "and removed once it clears the material.");
      prm.declare_entry("Deposit thickness",
                        "0",
                        Patterns::Double(0.),
                        "The runout l_inf_m is the front of the main body "
                        "where the deposit is at least this thick [m] (0: "
                        "the rightmost particle of the main body).");
      prm.leave_subsection();
    }


    /// The constants of each constitutive law, one subsection per law.
    void
    declare_law_constants(ParameterHandler &prm)
    {
      prm.enter_subsection("Newtonian");
      prm.declare_entry("Viscosity",
                        "1e-3",
                        Patterns::Double(0.),
                        "Dynamic viscosity mu [Pa s].");
      prm.leave_subsection();

      prm.enter_subsection("Flow formulation");
      prm.declare_entry("Friction b1", "1.0", Patterns::Double(0.),
                        "Drucker-Prager friction coefficient b1 in "
                        "mu = (b2 + b1 p)/(3 eps_dot) [-].");
      prm.declare_entry("Cohesion b2", "1e-6", Patterns::Double(0.),
                        "Drucker-Prager cohesion b2 [Pa].");
      prm.leave_subsection();

      prm.enter_subsection("Strain-rate dependent");
      prm.declare_entry("Lower friction", "1.13", Patterns::Double(0.),
                        "mu_l: b1 as eps_dot -> 0 [-].");
      prm.declare_entry("Upper friction", "1.017", Patterns::Double(0.),
                        "mu_u: b1 as eps_dot -> infinity [-].");
      prm.declare_entry("Characteristic strain rate", "25", Patterns::Double(0.),
                        "eps_dot*: the rate at which b1 is halfway between "
                        "mu_l and mu_u [1/s].");
      prm.declare_entry("Cohesion b2", "1e-6", Patterns::Double(0.),
                        "Cohesion b2 [Pa].");
      prm.declare_entry("Dilatancy", "false", Patterns::Bool(),
                        "Add beta(eps_s) = beta* (eps_s/eps_s*) exp(1 - "
                        "eps_s/eps_s*) to b1, with eps_s the accumulated "
                        "deviatoric shear strain of the particles.");
      prm.declare_entry("Dilatancy peak", "0.1", Patterns::Double(0.),
                        "beta*: the largest dilatancy contribution [-].");
      prm.declare_entry("Dilatancy strain", "0.1", Patterns::Double(0.),
                        "eps_s*: the accumulated strain of the peak [-].");
      prm.leave_subsection();

      prm.enter_subsection("mu(I)");
      prm.declare_entry("Static friction", "0.38", Patterns::Double(0.),
                        "mu_s = tan(theta_1) [-].");
      prm.declare_entry("Limit friction", "0.64", Patterns::Double(0.),
                        "mu_2 = tan(theta_2), reached as I -> infinity [-].");
      prm.declare_entry("I0", "0.279", Patterns::Double(0.),
                        "Inertial number at which mu is halfway [-].");
      prm.declare_entry("Grain diameter", "5e-4", Patterns::Double(0.),
                        "d in I = gamma_dot d / sqrt(p / rho_s) [m].");
      prm.declare_entry("Grain density", "2500", Patterns::Double(0.),
                        "rho_s in I [kg/m^3].");
      prm.leave_subsection();

      prm.enter_subsection("Bingham");
      prm.declare_entry("Plastic viscosity", "1e-3", Patterns::Double(0.),
                        "Viscosity above the yield stress [Pa s].");
      prm.declare_entry("Yield stress", "10", Patterns::Double(0.),
                        "tau_y [Pa].");
      prm.leave_subsection();
    }


    /// How the visco-plastic laws regularise eps_dot -> 0.
    void
    declare_regularisation(ParameterHandler &prm)
    {
      prm.enter_subsection("Viscosity regularisation");
      prm.declare_entry("Type", "minimum strain rate",
                        Patterns::Selection(
                          "minimum strain rate|viscosity cap|Papanastasiou"),
                        "How the visco-plastic laws (flow formulation, "
                        "strain-rate dependent, mu(I), Bingham) treat "
                        "eps_dot -> 0, where their viscosity is infinite. "
                        "'minimum strain rate': eps_dot is replaced by "
                        "sqrt(eps_dot^2 + eps_min^2), smooth and bounded by "
                        "a cap that scales with the pressure; 'viscosity "
                        "cap': mu = min(mu, mu_max); 'Papanastasiou': the "
                        "yield stress is multiplied by 1 - exp(-m eps_dot).");
      prm.declare_entry("Minimum strain rate", "1e-3", Patterns::Double(0.),
                        "eps_min of 'minimum strain rate' [1/s].");
      prm.declare_entry("Maximum viscosity", "1e6", Patterns::Double(0.),
                        "mu_max of 'viscosity cap' [Pa s].");
      prm.declare_entry("Papanastasiou exponent", "1e3", Patterns::Double(0.),
                        "m of 'Papanastasiou' [s].");
      prm.leave_subsection();
    }


    /// Material: density, bulk modulus, gravity and the law.
    void
    declare_material(ParameterHandler &prm)
    {
      prm.enter_subsection("Material");
      prm.declare_entry("Density",
                        "1000",
                        Patterns::Double(0.),
                        "Density rho [kg/m^3].");
      prm.declare_entry("Bulk modulus",
                        "2.2e9",
                        Patterns::Double(0.),
                        "Bulk modulus kappa of the quasi-incompressible mass "
                        "balance [Pa].");
      prm.declare_entry("Gravity",
                        "9.81",
                        Patterns::Double(0.),
                        "Magnitude of the gravitational acceleration, "
                        "pointing in -y [m/s^2].");
      prm.declare_entry("Rheology",
                        "newtonian",
                        Patterns::Selection("newtonian|flow formulation|"
                                            "strain-rate dependent|mu(I)|bingham"),
                        "Constitutive law; its constants are in the "
                        "subsection of the same name.");
      declare_law_constants(prm);
      declare_regularisation(prm);
      prm.leave_subsection();
    }


    /// Remeshing: spacing, alpha shape, particle insertion and removal.
    void
    declare_remeshing(ParameterHandler &prm)
    {
      prm.enter_subsection("Remeshing");
      prm.declare_entry("Particle spacing",
                        "2.38125e-3",
                        Patterns::Double(0.),
                        "Characteristic particle spacing h [m]: the initial "
                        "grid spacing and the length scale of the alpha shape.");
      prm.declare_entry("Maximum particles",
                        "1000000",
                        Patterns::Integer(1),
                        "Largest number of particles (material and wall) a run "
                        "may have: a scene whose spacing would create more is "
                        "rejected before it starts, and a run whose particle "
                        "insertion takes it beyond this stops. A guard against "
                        "a mistyped spacing; raise it for larger runs (peak "
                        "memory is in doc/benchmark_growth.md).");
      prm.declare_entry("Alpha",
                        "1.2",
                        Patterns::Double(0.),
                        "Alpha-shape parameter: a Delaunay triangle is kept "
                        "if its circumradius is at most Alpha * h.");
      prm.declare_entry("Free-surface alpha",
                        "0",
                        Patterns::Double(0.),
                        "A smaller Alpha for a Delaunay triangle whose three "
                        "vertices were all exposed at the last remesh (on its "
                        "free surface, or in no triangle: a drop, a dry wall): "
                        "such a triangle closes a gap across the free surface "
                        "and adds area that was empty. 0: Alpha, i.e. no "
                        "separate rule. Between 0 and Alpha.");
      prm.declare_entry("Volume correction time",
                        "0",
                        Patterns::Double(0.),
                        "[s] Relaxation time T of a volume correction: the mass "
                        "equation imposes a mean rate div v = -(A/A_0 - 1) / T "
                        "(shared out as Volume correction weighting says), so "
                        "the area the remeshing adds (or removes) returns to "
                        "the initial area A_0 over about T. 0: off (the "
                        "continuum's div v = 0). Else at least Time "
                        "stepping/Maximum time step.");
      prm.declare_entry("Volume correction weighting",
                        "strain rate",
                        Patterns::Selection("strain rate|uniform"),
                        "How the volume correction's rate is shared out. strain "
                        "rate (P1-P1): in proportion to each cell's effective "
                        "strain rate, and never faster than it, so that material "
                        "at rest stays at rest. uniform: the same rate in every "
                        "cell, which sets cells at rest moving (and at yield).");
      prm.declare_entry("Removal distance",
                        "0.4",
                        Patterns::Double(0., 1.),
                        "A material particle closer than this * h to another "
                        "one is removed (merged into it).");
      prm.declare_entry("Insertion radius",
                        "1.0",
                        Patterns::Double(0.),
                        "A particle is inserted at the centroid of a kept "
                        "triangle whose circumradius exceeds this * h. Must be "
                        "smaller than Alpha.");
      prm.declare_entry("Drop dry wall triangles",
                        "true",
                        Patterns::Bool(),
                        "Discard a triangle with two wall particles whose "
                        "material-wall edge is on the boundary: it spans the "
                        "dry wall above or ahead of a contact line and would "
                        "otherwise pull the free surface up the wall.");
      prm.declare_entry("Remesh displacement",
                        "0",
                        Patterns::Double(0., 0.5),
                        "Remesh (Delaunay, alpha shape, particle insertion and "
                        "removal, new DoFs) only once a particle has moved "
                        "this fraction of the particle spacing since the last "
                        "remesh. In between, the mesh moves with the particles "
                        "and keeps its DoFs, sparsity pattern and symbolic "
                        "factorisation. 0: remesh every step, as the "
                        "publication does. Trades accuracy for speed: see "
                        "doc/results.md.");
      prm.declare_entry("Remesh interval",
                        "0",
                        Patterns::Double(0.),
                        "[s] Remesh at the times k * this (k = 1, 2, ...), the "
                        "steps shortened to land on them, and in between only "
                        "once a particle has moved Remesh displacement * h "
                        "(0: never). The remesh times then do not depend on "
                        "the time step, as a study of the time-step error "
                        "needs. Within two steps of a remesh time the rest "
                        "is split into two equal steps (a multiple of the "
                        "time step keeps it). 0: off (the displacement alone "
                        "decides). Else at least Time stepping/Maximum time "
                        "step.");
      prm.declare_entry("Cell order",
                        "alpha shape",
                        Patterns::Selection("alpha shape|particles"),
                        "Order of the cells of each rebuilt mesh, which the "
                        "DoF numbers follow. alpha shape: CGAL's face order, "
                        "scattered over the domain. particles: by the lowest "
                        "particle indices of each triangle, so that neighbours "
                        "in the initial particle grid stay neighbours in "
                        "memory, and the assembly touches fewer cache "
                        "lines: 7% off a step at 45 000 particles on one "
                        "thread, nothing measurable at 4 000 "
                        "(doc/benchmark_notes.md). The results differ by the "
                        "solvers' round-off. With particles, the P1-P1 "
                        "assembly also runs on the DEAL_II_NUM_THREADS "
                        "threads, with the same results to the bit.");
      prm.leave_subsection();
    }


    /// Time stepping: step bounds, the Courant number, step cuts.
    void
    declare_time_stepping(ParameterHandler &prm)
    {
      prm.enter_subsection("Time stepping");
      prm.declare_entry("End time",
                        "0.15",
                        Patterns::Double(0.),
                        "Simulated time at which the run ends [s].");
      prm.declare_entry("Maximum time step",
                        "1e-3",
                        Patterns::Double(0.),
                        "Upper bound dt_max of the adaptive time step [s].");
      prm.declare_entry("Maximum time step at rest",
                        "0",
                        Patterns::Double(0.),
                        "Upper bound of the time step once the flow has come "
                        "to rest: after some particle has reached the rest "
                        "speed, while no particle is faster than it, dt grows "
                        "(by the step growth factor per step) up to this "
                        "bound instead of dt_max [s]. 0: off, dt_max "
                        "throughout. The steps of a deposit at rest cost more "
                        "nonlinear iterations than those of the flow.");
      prm.declare_entry("Rest speed",
                        "1e-3",
                        Patterns::Double(0.),
                        "With a maximum time step at rest: the flow is at rest "
                        "while no particle is faster than this [m/s] (but for "
                        "the few that `Moving fraction at rest` allows).");
      prm.declare_entry("Moving fraction at rest",
                        "0",
                        Patterns::Double(0., 1.),
                        "With a maximum time step at rest: the flow still "
                        "counts as at rest while at most this fraction of the "
                        "material particles, rounded up to a whole particle, "
                        "is faster than the rest speed. A particle at the "
                        "free surface by a wall can creep above the rest speed "
                        "long after the deposit has stopped. 0: every "
                        "particle must be slower; below 1.");
      prm.declare_entry("Minimum time step",
                        "1e-7",
                        Patterns::Double(0.),
                        "No step is shorter: a step cut below this size, or a "
                        "stable step C h / |v|max below it, stops the run [s].");
      prm.declare_entry("Step growth factor",
                        "2",
                        Patterns::Double(1.),
                        "A step is at most this many times the last accepted "
                        "one, so that after a cut dt grows back gradually "
                        "instead of failing again at dt_max.");
      prm.declare_entry("Maximum steps",
                        "0",
                        Patterns::Integer(0),
                        "Stop after this many steps, before the end time, "
                        "with the summary of the state reached (0: no "
                        "limit). For quick looks; --restart continues.");
      prm.declare_entry("Courant number",
                        "0.4",
                        Patterns::Double(0.),
                        "C in dt = min(dt_max, C h / |v|_max).");
      prm.declare_entry("On failure",
                        "cut step",
                        Patterns::Selection("cut step|stop"),
                        "What to do when the nonlinear solve fails or an "
                        "element would invert: halve the step and retry, or "
                        "stop the run with a message.");
      prm.leave_subsection();
    }


    /// Flow solver: the elements and their stabilisation.
    void
    declare_discretisation(ParameterHandler &prm)
    {
      prm.declare_entry("Discretisation",
                        "P1-P1 PSPG",
                        Patterns::Selection("P1-P1 PSPG|Taylor-Hood"),
                        "Velocity-pressure elements: equal-order linear with "
                        "PSPG stabilisation, or P2-P1 Taylor-Hood.");
      prm.declare_entry("Taylor-Hood edge velocity",
                        "carried",
                        Patterns::Selection("interpolated|carried"),
                        "v_n at the edge midpoints of a Taylor-Hood mesh. "
                        "carried: the last step's solution there if the same "
                        "two particles shared an edge in the last mesh, else "
                        "the mean of the two. interpolated: always the mean "
                        "(drops the quadratic part of v_n at every remesh, "
                        "which makes granular columns unstable).");
      prm.declare_entry("PSPG viscous constant",
                        "4",
                        Patterns::Double(0.),
                        "c_mu in tau = 1/(c_mu mu/h^2 + c_rho rho/dt).");
      prm.declare_entry("PSPG inertia constant",
                        "2",
                        Patterns::Double(0.),
                        "c_rho in tau = 1/(c_mu mu/h^2 + c_rho rho/dt).");
      prm.declare_entry("PSPG time scale",
                        "0",
                        Patterns::Double(0.),
                        "[s] T > 0: tau = 1/(c_mu mu/h^2 + c_rho rho/T), the "
                        "same whatever the step; 0: T = dt, so that tau, and "
                        "with it the solution, changes with dt and shrinks "
                        "with it (less pressure stabilisation as dt -> 0). A "
                        "fixed T lets the results converge as dt shrinks "
                        "(doc/results.md, \"Orders in the time step\").");
      prm.declare_entry("PSPG inertia residual",
                        "false",
                        Patterns::Bool(),
                        "Include rho (v - v_n)/dt in the PSPG residual. true: "
                        "consistent (free fall is exact), non-symmetric "
                        "matrix. false: symmetric quasi-definite matrix "
                        "(allows the LDLT packages), still exact for "
                        "hydrostatics.");
      prm.declare_entry("Lag stabilisation",
                        "true",
                        Patterns::Bool(),
                        "true: the PSPG parameter tau_K of each cell is "
                        "computed once per solve, from the first nonlinear "
                        "iterate (v_n, p_n), and kept over the iterations. "
                        "false: recomputed from each iterate. Recomputing "
                        "it couples tau_K, the pressure and a pressure-"
                        "dependent viscosity: where the frictional strength "
                        "vanishes (tension near the free surface) the "
                        "iteration then cycles instead of converging, and "
                        "tall columns stall at start-up (doc/results.md).");
      prm.declare_entry("Reassemble viscous part only",
                        "true",
                        Patterns::Bool(),
                        "P1-P1 with Lag stabilisation = true and a nonlinear "
                        "rheology: only the viscous block depends on the "
                        "iterate. true: the first Picard iteration of a solve "
                        "stores the other terms, the later ones add the new "
                        "viscous block to that copy (the same system up to "
                        "round-off, faster). false: every iteration assembles "
                        "every term.");
    }


    /// Flow solver: the iteration on the viscosity.
    void
    declare_nonlinear_solver(ParameterHandler &prm)
    {
      prm.declare_entry("Nonlinear tolerance",
                        "1e-4",
                        Patterns::Double(0.),
                        "Relative change of the solution at which the Picard "
                        "iteration on the viscosity stops.");
      prm.declare_entry("Nonlinear velocity scale",
                        "0",
                        Patterns::Double(0.),
                        "[m/s] Floor of the velocity norm in the Picard stopping "
                        "test: the iteration stops when the RMS change of the "
                        "velocity DoFs is at most Nonlinear tolerance times "
                        "max(their RMS value, this scale). 0: purely relative. A "
                        "scale well below the flow's velocities stops the "
                        "iterations early only where everything is nearly at "
                        "rest, where the relative change is noise.");
      prm.declare_entry("Nonlinear error estimate",
                        "false",
                        Patterns::Bool(),
                        "Also stop the Picard iteration when the error estimated "
                        "from its contraction is at most Nonlinear tolerance: "
                        "with q = c_k / c_(k-1) < 1 the ratio of the last two "
                        "relative changes, an iteration that goes on contracting "
                        "by q is q/(1-q) c_k from its limit. Where it contracts "
                        "fast (q < 1/2) this saves the solve that only confirms "
                        "convergence, and the accepted iterate is within about "
                        "the tolerance of the limit instead of a fraction of it; "
                        "where it contracts slowly the plain test stops first, as "
                        "without it. Trades accuracy for speed: see "
                        "doc/results.md.");
      prm.declare_entry("Maximum nonlinear iterations",
                        "50",
                        Patterns::Integer(1),
                        "Picard iterations before the solve counts as failed "
                        "(or, with At iteration limit = accept, is accepted).");
      prm.declare_entry("At iteration limit",
                        "fail",
                        Patterns::Selection("fail|accept"),
                        "What a nonlinear solve that reaches Maximum nonlinear "
                        "iterations without meeting Nonlinear tolerance does. "
                        "fail: the step fails (and is cut, as Time stepping/On "
                        "failure says). accept: the last Picard solution is "
                        "taken as the step's solution; with Maximum nonlinear "
                        "iterations = 1 this is a semi-implicit scheme, the "
                        "viscosity lagged from the last step. Trades accuracy "
                        "for speed: see doc/results.md.");
      prm.declare_entry("Nonlinear solver",
                        "Anderson",
                        Patterns::Selection("Picard|Anderson"),
                        "Picard: the next iterate is the solution of the "
                        "system linearised at the last one. Anderson: the "
                        "next iterate combines the last Picard solutions so "
                        "that the linearised residual is least (same cost "
                        "per iteration, far fewer iterations for plastic "
                        "flow, where Picard contracts slowly).");
      prm.declare_entry("Newton fraction",
                        "0",
                        Patterns::Double(0., 1.),
                        "P1-P1: fraction of the Newton term (the strain-rate "
                        "derivative of the viscosity) in the matrix of each "
                        "nonlinear iteration. 0: Picard (the viscosity of the "
                        "last iterate). 1: Newton in the velocity, with the "
                        "pressure in the viscosity lagged (the matrix stays "
                        "symmetric). In between: the tangent's loss of "
                        "stiffness along the flow direction is damped, which "
                        "keeps the iteration from cycling on a nearly "
                        "rigid-plastic law.");
      prm.declare_entry("Anderson depth",
                        "5",
                        Patterns::Integer(1, 50),
                        "Number of previous iterates Anderson acceleration "
                        "combines.");
      prm.declare_entry("Anderson across steps",
                        "false",
                        Patterns::Bool(),
                        "Anderson only: keep the secant pairs of a step's "
                        "iterations for the next step (over a remesh they "
                        "follow the particles; an inserted particle starts "
                        "with none), as long as the time step is the same. "
                        "They then already act on the first Picard solution "
                        "of a step. Where they make the next iterate worse "
                        "(its change exceeds the first one), the step goes "
                        "back to its first Picard solution and the pairs are "
                        "left out of the next 1, 2, 4, ... 64 steps. false: "
                        "each step starts without pairs. Measured: 30% fewer "
                        "iterations on the mesh-study column (fastest "
                        "converged setting), 16-22% on the calibration "
                        "cases, but round-off moves Al2O3 test 1's runout "
                        "over 3.3% instead of 0.6% (doc/results.md).");
    }


    /// Flow solver: the linear solver of each iteration.
    void
    declare_linear_solver(ParameterHandler &prm)
    {
      prm.declare_entry("Linear solver",
                        "direct",
                        Patterns::Selection("direct|iterative|block AMG"),
                        "direct: a sparse direct solver (Direct solver "
                        "package); iterative: GMRES with an ILU "
                        "preconditioner; block AMG: FGMRES from the last "
                        "iterate, preconditioned by the block triangular "
                        "[A G; 0 S] with one algebraic multigrid V-cycle "
                        "(Trilinos ML) for the velocity block A and one for "
                        "the approximate Schur complement S = P - D diag(A)^-1 "
                        "G. Its work per iteration grows like the number of "
                        "unknowns, but on the mesh-study column its solves took "
                        "2.5-4.6 times as long as Supernodal_LDLT's from 1.5 to 0.375 "
                        "mm, and its iterations grow with refinement "
                        "(doc/benchmark_notes.md).");
      prm.declare_entry("Direct solver package",
                        "Supernodal_LDLT",
                        Patterns::Selection(direct_solver_package_names()),
                        "Sparse direct solver: Trilinos Amesos (KLU, MUMPS), "
                        "Eigen (supernodal LU; simplicial LDLT), or this "
                        "code's supernodal LDLT (multifrontal, dense blocks "
                        "by Eigen). Supernodal_LDLT_single holds that factor "
                        "in single precision and refines each solution in "
                        "double to Direct backward error (a solve whose "
                        "refinement does not get there is redone with the "
                        "double factor, as are the mesh's later solves): on "
                        "the first steps of the mesh-study column its solves take 7%, 22% and 25% less time at "
                        "1.5, 0.75 and 0.375 mm, and the results differ by "
                        "round-off (doc/benchmark_notes.md). The LDLT packages "
                        "need a symmetric "
                        "quasi-definite system: P1-P1 with PSPG inertia "
                        "residual = false, or Taylor-Hood with finite bulk "
                        "modulus.");
      prm.declare_entry("Reuse factorisation",
                        "false",
                        Patterns::Bool(),
                        "LDLT packages only: the second and later nonlinear "
                        "iterations of a step solve with BiCGSTAB (to Linear "
                        "tolerance, at most 20 iterations) preconditioned by "
                        "the LDLT factor of an earlier iteration, and "
                        "refactorise only when that fails. false: factorise "
                        "every iteration. Measured on the 1.5 mm mesh-study "
                        "column: BiCGSTAB often takes 8-20 iterations, and the "
                        "linear solves take four times as long as with a "
                        "factorisation per iteration (doc/benchmark_notes.md).");
      prm.declare_entry("Chord stopping test",
                        "false",
                        Patterns::Bool(),
                        "LDLT packages only: from the third nonlinear iteration "
                        "of a step on, before the new matrix is factorised, the "
                        "factor of the last iteration is applied to the new "
                        "residual (one chord step). If the change that step "
                        "gives already passes the stopping test, its iterate is "
                        "the step's solution and the factorisation, which would "
                        "only confirm convergence, is skipped. false: every "
                        "iteration factorises. Measured on the mesh-study "
                        "column (fastest converged setting, one thread): "
                        "5-13% less wall time, the accepted chord iterates "
                        "within 0.9 times Nonlinear tolerance of the Picard "
                        "solutions they replace; with Anderson across steps "
                        "78.6-81.5 s against 79.1-84.7 s (three pairs); on the "
                        "calibration cases 21% fewer factorisations, Al2O3 "
                        "test 1 1.4-2.0% shorter (doc/benchmark_notes.md).");
      prm.declare_entry("Direct backward error",
                        "1e-12",
                        Patterns::Double(0.),
                        "LDLT packages (no pivoting): after each solve, the normwise "
                        "backward error |b - A x| / (|A| |x| + |b|) must be at most "
                        "this; iterative refinement with the factor brings it there, "
                        "else the solve fails (a numerical failure). A float factor "
                        "(Supernodal_LDLT_single) gives 1e-8 to 1e-6 before "
                        "refinement: 1e-6 skips its refinement (faster solves, "
                        "more step cuts in nearly rigid material; "
                        "doc/benchmark_notes.md).");
      prm.declare_entry("Wide vector kernels",
                        "true",
                        Patterns::Bool(),
                        "Supernodal_LDLT_single on a processor with AVX2 and "
                        "FMA: its dense kernels in those instructions (found at "
                        "run time): factorisations 20-30% faster on the "
                        "mesh-study column's systems, results that differ from "
                        "the portable kernels' by round-off "
                        "(doc/benchmark_notes.md). false: the portable kernels "
                        "(Short vector kernels), as on other processors.");
      prm.declare_entry("Short vector kernels",
                        "true",
                        Patterns::Bool(),
                        "Supernodal_LDLT_single without the wide kernels (no "
                        "AVX2, or Wide vector kernels = false): its dense "
                        "kernels in vectors of four floats, which every x86-64 "
                        "(SSE2) and 64-bit ARM processor has: factorisations "
                        "about 12% faster than Eigen's loops on the mesh-study "
                        "column, results that differ from theirs by round-off "
                        "(doc/benchmark_notes.md). false: Eigen's loops, as in "
                        "the double factor.");
      prm.declare_entry("Maximum refinement steps",
                        "5",
                        Patterns::Integer(0, 100),
                        "Iterative refinement steps allowed per LDLT solve.");
      prm.declare_entry("Linear tolerance",
                        "1e-10",
                        Patterns::Double(0.),
                        "Residual of the iterative linear solvers, relative "
                        "to the norm of the (scaled) right-hand side.");
      prm.declare_entry("Linear reduction",
                        "0",
                        Patterns::Double(0., 1.),
                        "block AMG only: FGMRES also stops once the residual "
                        "is this fraction of the residual of its initial "
                        "guess, the last Picard iterate (0: off, Linear "
                        "tolerance alone). That residual need not shrink as "
                        "the Picard iteration converges (where the viscosity "
                        "changes by orders of magnitude between iterates), "
                        "and then the Picard iteration can stall at a "
                        "relative change of about this size (the Bingham "
                        "channel of tests/nonlinear_solvers.cc, at 1e-2 and "
                        "1e-4). On the mesh-study column 1e-2 took at most 10% "
                        "more Picard iterations than 0.");
      prm.declare_entry("Maximum linear iterations",
                        "1000",
                        Patterns::Integer(1),
                        "Iterations of the iterative linear solver.");
      prm.declare_entry("ILU fill",
                        "1",
                        Patterns::Integer(0, 10),
                        "Fill level of the ILU preconditioner.");
    }


    /// Flow solver: discretisation, nonlinear and linear solvers.
    void
    declare_flow_solver(ParameterHandler &prm)
    {
      prm.enter_subsection("Flow solver");
      declare_discretisation(prm);
      declare_nonlinear_solver(prm);
      declare_linear_solver(prm);
      prm.leave_subsection();
    }


    /// Checks: bounds on the summary values, the largest area change.
    void
    declare_checks(ParameterHandler &prm)
    {
      prm.enter_subsection("Checks");
      prm.declare_entry("Bounds",
                        "",
                        Patterns::Anything(),
                        "Conditions on summary values, separated by ';', "
                        "e.g. 'abs(area_change_rel) <= 0.01; front_x_m >= "
                        "0.07'. Each is printed with yes/NO at the end of the "
                        "run; if one fails, the exit code is 4.");
      prm.declare_entry("Maximum area change",
                        "0.25",
                        Patterns::Double(0.),
                        "Stop the run (numerical failure, exit code 3) when "
                        "the area of the mesh differs from the initial one "
                        "by more than this fraction. Such a change means an "
                        "unstable solution: the material was torn apart and "
                        "the alpha shape spans empty space, or it collapsed. "
                        "The largest change of a stable run measured so far "
                        "is 9.5% (doc/extreme_cases.md). 0: no check.");
      prm.leave_subsection();
    }


    /// Output: directory, intervals, timing.
    void
    declare_output(ParameterHandler &prm)
    {
      prm.enter_subsection("Output");
      prm.declare_entry("Directory",
                        "output",
                        Patterns::DirectoryName(),
                        "Where time_series.csv, summary.csv and the ParaView "
                        "files are written (created if missing).");
      prm.declare_entry("VTU interval",
                        "10",
                        Patterns::Integer(0),
                        "Write ParaView output every this many steps (0: "
                        "never; the final state is always written if > 0).");
      prm.declare_entry("Print interval",
                        "10",
                        Patterns::Integer(0),
                        "Print a progress line every this many steps "
                        "(0: only the final summary). Progress goes to "
                        "stderr: in place on a terminal, else one line each.");
      prm.declare_entry("Overwrite",
                        "false",
                        Patterns::Bool(),
                        "Replace the results of an earlier run in Directory. "
                        "false: a run refuses to start there (step-pfem "
                        "--overwrite sets this to true).");
      prm.declare_entry("Checkpoint interval",
                        "500",
                        Patterns::Integer(0),
                        "Write checkpoint.bin every this many steps and at "
                        "the end (0: never); step-pfem --restart continues "
                        "from it.");
      prm.declare_entry("Timing",
                        "false",
                        Patterns::Bool(),
                        "Measure the wall time of each phase and write "
                        "timing.csv (for benchmarks; keep off in tests). A run "
                        "continued with --restart times only its own part.");
      prm.leave_subsection();
    }


    /// The entries of section Scene.
    Parameters::Scene
    parse_scene(ParameterHandler &prm)
    {
      Parameters::Scene scene;
      prm.enter_subsection("Scene");
      scene.type         = prm.get("Type");
      scene.block_width  = prm.get_double("Block width");
      scene.block_height = prm.get_double("Block height");
      scene.tank_width   = prm.get_double("Tank width");
      scene.tank_height  = prm.get_double("Tank height");
      scene.wall_layers  = prm.get_integer("Wall layers");
      scene.hexagonal_arrangement = prm.get("Particle arrangement") == "hexagonal";
      scene.normalised_end_time = prm.get_double("Normalised end time");
      scene.door_speed          = prm.get_double("Door speed");
      scene.deposit_thickness   = prm.get_double("Deposit thickness");
      prm.leave_subsection();
      return scene;
    }


    /// The entries of section Material and its subsections.
    Parameters::Material
    parse_material(ParameterHandler &prm)
    {
      Parameters::Material material;
      prm.enter_subsection("Material");
      material.density      = prm.get_double("Density");
      material.bulk_modulus = prm.get_double("Bulk modulus");
      material.gravity      = prm.get_double("Gravity");
      material.rheology     = prm.get("Rheology");
      prm.enter_subsection("Newtonian");
      material.newtonian_viscosity = prm.get_double("Viscosity");
      prm.leave_subsection();
      prm.enter_subsection("Flow formulation");
      material.friction_b1 = prm.get_double("Friction b1");
      material.cohesion_b2 = prm.get_double("Cohesion b2");
      prm.leave_subsection();
      prm.enter_subsection("Strain-rate dependent");
      material.mu_lower     = prm.get_double("Lower friction");
      material.mu_upper     = prm.get_double("Upper friction");
      material.eps_dot_star = prm.get_double("Characteristic strain rate");
      // cohesion_b2 is the b2 of the law in use; each law has its own entry.
      if (material.rheology == "strain-rate dependent")
        material.cohesion_b2 = prm.get_double("Cohesion b2");
      material.dilatancy  = prm.get_bool("Dilatancy");
      material.beta_star  = prm.get_double("Dilatancy peak");
      material.eps_s_star = prm.get_double("Dilatancy strain");
      prm.leave_subsection();
      prm.enter_subsection("mu(I)");
      material.mu_i_static    = prm.get_double("Static friction");
      material.mu_i_limit     = prm.get_double("Limit friction");
      material.mu_i_i0        = prm.get_double("I0");
      material.grain_diameter = prm.get_double("Grain diameter");
      material.grain_density  = prm.get_double("Grain density");
      prm.leave_subsection();
      prm.enter_subsection("Bingham");
      material.bingham_viscosity    = prm.get_double("Plastic viscosity");
      material.bingham_yield_stress = prm.get_double("Yield stress");
      prm.leave_subsection();
      prm.enter_subsection("Viscosity regularisation");
      material.regularisation         = prm.get("Type");
      material.min_strain_rate        = prm.get_double("Minimum strain rate");
      material.max_viscosity          = prm.get_double("Maximum viscosity");
      material.papanastasiou_exponent = prm.get_double("Papanastasiou exponent");
      prm.leave_subsection();
      prm.leave_subsection();
      return material;
    }


    /// The entries of section Remeshing.
    Parameters::Remeshing
    parse_remeshing(ParameterHandler &prm)
    {
      Parameters::Remeshing remeshing;
      prm.enter_subsection("Remeshing");
      remeshing.particle_spacing = prm.get_double("Particle spacing");
      remeshing.alpha            = prm.get_double("Alpha");
      remeshing.max_particles    = prm.get_integer("Maximum particles");
      remeshing.free_surface_alpha = prm.get_double("Free-surface alpha");
      remeshing.removal_distance = prm.get_double("Removal distance");
      remeshing.volume_correction_time = prm.get_double("Volume correction time");
      remeshing.volume_correction_by_strain_rate =
        prm.get("Volume correction weighting") == "strain rate";
      remeshing.insertion_radius = prm.get_double("Insertion radius");
      remeshing.drop_dry_wall_triangles = prm.get_bool("Drop dry wall triangles");
      remeshing.remesh_displacement     = prm.get_double("Remesh displacement");
      remeshing.remesh_interval         = prm.get_double("Remesh interval");
      remeshing.cell_order              = prm.get("Cell order") == "particles" ?
                                            CellOrder::particles :
                                            CellOrder::alpha_shape;
      prm.leave_subsection();
      return remeshing;
    }


    /// The entries of section Time stepping.
    Parameters::TimeStepping
    parse_time_stepping(ParameterHandler &prm)
    {
      Parameters::TimeStepping time;
      prm.enter_subsection("Time stepping");
      time.end_time       = prm.get_double("End time");
      time.max_time_step  = prm.get_double("Maximum time step");
      time.rest_time_step = prm.get_double("Maximum time step at rest");
      time.rest_speed     = prm.get_double("Rest speed");
      time.rest_moving_fraction = prm.get_double("Moving fraction at rest");
      time.min_time_step  = prm.get_double("Minimum time step");
      time.max_steps      = prm.get_integer("Maximum steps");
      time.growth_factor  = prm.get_double("Step growth factor");
      time.courant_number = prm.get_double("Courant number");
      time.on_failure     = (prm.get("On failure") == "stop") ?
                              FailurePolicy::stop :
                              FailurePolicy::cut_step;
      prm.leave_subsection();
      return time;
    }


    /// The entries of section Flow solver.
    Parameters::FlowSolver
    parse_flow_solver(ParameterHandler &prm)
    {
      Parameters::FlowSolver solver;
      prm.enter_subsection("Flow solver");
      solver.discretisation = (prm.get("Discretisation") == "Taylor-Hood") ?
                                Discretisation::taylor_hood :
                                Discretisation::p1p1_pspg;
      solver.carry_edge_velocities = prm.get("Taylor-Hood edge velocity") == "carried";
      solver.pspg_viscous_constant    = prm.get_double("PSPG viscous constant");
      solver.pspg_inertia_constant    = prm.get_double("PSPG inertia constant");
      solver.pspg_time_scale          = prm.get_double("PSPG time scale");
      solver.pspg_inertia_residual    = prm.get_bool("PSPG inertia residual");
      solver.lag_stabilisation        = prm.get_bool("Lag stabilisation");
      solver.reassemble_viscous_only  = prm.get_bool("Reassemble viscous part only");
      solver.nonlinear_tolerance      = prm.get_double("Nonlinear tolerance");
      solver.nonlinear_velocity_scale = prm.get_double("Nonlinear velocity scale");
      solver.max_nonlinear_iterations = prm.get_integer("Maximum nonlinear iterations");
      solver.nonlinear_error_estimate = prm.get_bool("Nonlinear error estimate");
      solver.accept_at_iteration_limit = prm.get("At iteration limit") == "accept";
      solver.anderson_acceleration    = prm.get("Nonlinear solver") == "Anderson";
      solver.anderson_depth           = prm.get_integer("Anderson depth");
      solver.anderson_across_steps    = prm.get_bool("Anderson across steps");
      solver.newton_fraction          = prm.get_double("Newton fraction");
      const std::string linear_solver = prm.get("Linear solver");
      solver.linear_solver = linear_solver == "iterative" ? LinearSolverKind::iterative :
                             linear_solver == "block AMG" ? LinearSolverKind::block_amg :
                                                            LinearSolverKind::direct;
      solver.direct_solver_package =
        direct_solver_package_named(prm.get("Direct solver package"));
      solver.reuse_factorisation   = prm.get_bool("Reuse factorisation");
      solver.chord_stopping_test   = prm.get_bool("Chord stopping test");
      solver.linear_tolerance      = prm.get_double("Linear tolerance");
      solver.linear_reduction      = prm.get_double("Linear reduction");
      solver.direct_backward_error = prm.get_double("Direct backward error");
      solver.wide_vector_kernels   = prm.get_bool("Wide vector kernels");
      solver.short_vector_kernels  = prm.get_bool("Short vector kernels");
      solver.max_refinement_steps  = prm.get_integer("Maximum refinement steps");
      solver.max_linear_iterations = prm.get_integer("Maximum linear iterations");
      solver.ilu_fill              = prm.get_integer("ILU fill");
      prm.leave_subsection();
      return solver;
    }


    /// The entries of section Output.
    Parameters::Output
    parse_output(ParameterHandler &prm)
    {
      Parameters::Output output;
      prm.enter_subsection("Output");
      output.directory      = prm.get("Directory");
      output.vtu_interval   = prm.get_integer("VTU interval");
      output.print_interval = prm.get_integer("Print interval");
      output.overwrite      = prm.get_bool("Overwrite");
      output.checkpoint_interval = prm.get_integer("Checkpoint interval");
      output.timing         = prm.get_bool("Timing");
      prm.leave_subsection();
      return output;
    }


    /// Remeshing entries that a pattern cannot check.
    void
    check_remeshing(const Parameters::Remeshing &remeshing)
    {
      const double h = remeshing.particle_spacing;
      require(h > 0, "Remeshing/Particle spacing", h, "must be > 0 [m]");
      require(remeshing.alpha > 0, "Remeshing/Alpha", remeshing.alpha, "must be > 0");
      require(remeshing.free_surface_alpha <= remeshing.alpha,
              "Remeshing/Free-surface alpha",
              remeshing.free_surface_alpha,
              "must be between 0 (off) and Remeshing/Alpha");
      require(remeshing.insertion_radius < remeshing.alpha,
              "Remeshing/Insertion radius",
              remeshing.insertion_radius,
              "must be smaller than Remeshing/Alpha");
    }


    /// Material entries that a pattern cannot check, for the law in use.
    void
    check_material(const Parameters::Material &material)
    {
      require(material.density > 0, "Material/Density", material.density, "must be > 0 [kg/m^3]");
      require(material.bulk_modulus > 0, "Material/Bulk modulus", material.bulk_modulus, "must be > 0 [Pa]");
      require(material.newtonian_viscosity > 0 || material.rheology != "newtonian",
              "Material/Newtonian/Viscosity",
              material.newtonian_viscosity,
              "must be > 0 [Pa s]");
      const std::string &law = material.rheology;
      if (law == "strain-rate dependent")
        {
          require(material.eps_dot_star > 0,
                  "Material/Strain-rate dependent/Characteristic strain rate",
                  material.eps_dot_star, "must be > 0 [1/s]");
          require(material.mu_upper > 0, "Material/Strain-rate dependent/Upper friction",
                  material.mu_upper, "must be > 0");
          require(!material.dilatancy || material.eps_s_star > 0,
                  "Material/Strain-rate dependent/Dilatancy strain", material.eps_s_star,
                  "must be > 0 when Dilatancy = true");
        }
      if (law == "mu(I)")
        {
          require(material.mu_i_limit >= material.mu_i_static, "Material/mu(I)/Limit friction",
                  material.mu_i_limit, "must be >= Static friction");
          require(material.mu_i_i0 > 0, "Material/mu(I)/I0", material.mu_i_i0, "must be > 0");
          require(material.grain_diameter > 0, "Material/mu(I)/Grain diameter",
                  material.grain_diameter, "must be > 0 [m]");
          require(material.grain_density > 0, "Material/mu(I)/Grain density",
                  material.grain_density, "must be > 0 [kg/m^3]");
        }
      if (law != "newtonian")
        {
          const std::string &type = material.regularisation;
          if (type == "minimum strain rate")
            require(material.min_strain_rate > 0,
                    "Material/Viscosity regularisation/Minimum strain rate",
                    material.min_strain_rate, "must be > 0 [1/s]");
          if (type == "viscosity cap")
            require(material.max_viscosity > 0,
                    "Material/Viscosity regularisation/Maximum viscosity",
                    material.max_viscosity, "must be > 0 [Pa s]");
          if (type == "Papanastasiou")
            require(material.papanastasiou_exponent > 0,
                    "Material/Viscosity regularisation/Papanastasiou exponent",
                    material.papanastasiou_exponent, "must be > 0 [s]");
        }
    }


    /// Time stepping entries, and the volume correction against the steps.
    void
    check_time_stepping(const Parameters::TimeStepping &time,
                        const Parameters::Remeshing    &remeshing,
                        const Parameters::FlowSolver   &solver)
    {
      require(time.end_time > 0, "Time stepping/End time", time.end_time, "must be > 0 [s]");
      require(time.max_time_step > 0, "Time stepping/Maximum time step", time.max_time_step, "must be > 0 [s]");
      require(time.min_time_step > 0 && time.min_time_step <= time.max_time_step,
              "Time stepping/Minimum time step",
              time.min_time_step,
              "must be > 0 and <= Maximum time step");
      require(time.rest_time_step == 0. || time.rest_time_step >= time.max_time_step,
              "Time stepping/Maximum time step at rest",
              time.rest_time_step,
              "must be 0 (off) or at least Time stepping/Maximum time step = " +
                number_text(time.max_time_step) + " [s]");
      require(time.rest_speed > 0, "Time stepping/Rest speed", time.rest_speed, "must be > 0 [m/s]");
      require(time.rest_moving_fraction >= 0. && time.rest_moving_fraction < 1.,
              "Time stepping/Moving fraction at rest",
              time.rest_moving_fraction,
              "must be in [0, 1)");
      const double longest_step = std::max(time.max_time_step, time.rest_time_step);
      require(remeshing.volume_correction_time == 0. ||
                remeshing.volume_correction_time >= longest_step,
              "Remeshing/Volume correction time",
              remeshing.volume_correction_time,
              "must be 0 (off) or at least the longest time step (Time stepping/Maximum "
              "time step, or Maximum time step at rest) = " +
                number_text(longest_step) + " [s]");
      if (remeshing.volume_correction_time > 0. && remeshing.volume_correction_by_strain_rate &&
          solver.discretisation != Discretisation::p1p1_pspg)
        throw InputError("Remeshing/Volume correction weighting = strain rate needs "
                         "Flow solver/Discretisation = P1-P1 PSPG: set it to uniform "
                         "for Taylor-Hood");
      require(time.courant_number > 0, "Time stepping/Courant number", time.courant_number, "must be > 0");
      require(remeshing.remesh_interval == 0. || remeshing.remesh_interval >= time.max_time_step,
              "Remeshing/Remesh interval",
              remeshing.remesh_interval,
              "must be 0 (off) or at least Time stepping/Maximum time step = " +
                number_text(time.max_time_step) + " [s]");
    }


    /// Flow solver entries that a pattern cannot check.
    void
    check_flow_solver(const Parameters::FlowSolver &solver)
    {
      require(solver.nonlinear_tolerance > 0, "Flow solver/Nonlinear tolerance", solver.nonlinear_tolerance, "must be > 0");
      require(solver.linear_tolerance > 0, "Flow solver/Linear tolerance", solver.linear_tolerance, "must be > 0");
      require(solver.direct_backward_error > 0 && solver.direct_backward_error < 1,
              "Flow solver/Direct backward error", solver.direct_backward_error, "must be in (0, 1)");
      require(solver.pspg_viscous_constant > 0, "Flow solver/PSPG viscous constant", solver.pspg_viscous_constant, "must be > 0");

      require(solver.newton_fraction == 0. || solver.discretisation == Discretisation::p1p1_pspg,
              "Flow solver/Newton fraction",
              solver.newton_fraction,
              "must be 0 with Discretisation = Taylor-Hood (the Newton term is P1-P1 only)");
      if (solver.anderson_across_steps &&
          (!solver.anderson_acceleration || solver.discretisation != Discretisation::p1p1_pspg))
        throw InputError("Flow solver/Anderson across steps = true needs Flow solver/Nonlinear "
                         "solver = Anderson and Discretisation = P1-P1 PSPG");
      if (solver.chord_stopping_test &&
          !(solver.linear_solver == LinearSolverKind::direct && solver.symmetric_package()))
        throw InputError("Flow solver/Chord stopping test = true needs Flow solver/Linear "
                         "solver = direct and Direct solver package = Supernodal_LDLT, "
                         "Supernodal_LDLT_single or Eigen_LDLT");
      if (solver.linear_solver == LinearSolverKind::direct && solver.symmetric_package() &&
          solver.discretisation == Discretisation::p1p1_pspg && solver.pspg_inertia_residual)
        throw InputError("Flow solver/Direct solver package = " +
                         package_name(solver.direct_solver_package) +
                         " needs a symmetric system: set Flow solver/PSPG inertia residual = false");
    }


    /// Scene entries against the spacing and gravity.
    void
    check_scene(const Parameters::Scene     &scene,
                const Parameters::Remeshing &remeshing,
                const Parameters::Material  &material)
    {
      const double h = remeshing.particle_spacing;
      std::ostringstream one_spacing;
      one_spacing << "must be at least one Remeshing/Particle spacing (" << h << " m)";
      require(scene.block_width >= h, "Scene/Block width", scene.block_width, one_spacing.str());
      require(scene.block_height >= h, "Scene/Block height", scene.block_height, one_spacing.str());
      require(scene.tank_width >= scene.block_width,
              "Scene/Tank width",
              scene.tank_width,
              "must be >= Scene/Block width (the block must fit in the tank)");
      require(scene.tank_height >= h, "Scene/Tank height", scene.tank_height, one_spacing.str());
      require_affordable_spacing(scene, remeshing);
      require(!scene.hexagonal_arrangement || scene.block_width + 1.5 * h < scene.tank_width,
              "Scene/Tank width", scene.tank_width,
              "must exceed Scene/Block width + 1.5 Remeshing/Particle spacing with Scene/Particle arrangement = hexagonal (room between the block and the right wall for a door)");
      require(scene.door_speed == 0. || scene.block_width + h < scene.tank_width,
              "Scene/Door speed", scene.door_speed,
              "needs room for the door: Block width + Particle spacing < Tank width");
      if (scene.normalised_end_time > 0.)
        require(material.gravity > 0., "Material/Gravity", material.gravity,
                "must be > 0 when Scene/Normalised end time is used (tau_c = sqrt(H/g))");
    }
  } // namespace



  std::string
  package_name(const DirectSolverPackage package)
  {
    for (const auto &[name, value] : direct_solver_packages)
      if (value == package)
        return name;
    AssertThrow(false, dealii::ExcInternalError());
    return "";
  }


  void
  Parameters::declare(ParameterHandler &prm)
  {
    declare_scene(prm);
    declare_material(prm);
    declare_remeshing(prm);
    declare_time_stepping(prm);
    declare_flow_solver(prm);
    declare_checks(prm);
    declare_output(prm);
  }


  void
  Parameters::parse(ParameterHandler &prm)
  {
    scene     = parse_scene(prm);
    material  = parse_material(prm);
    remeshing = parse_remeshing(prm);
    time      = parse_time_stepping(prm);
    solver    = parse_flow_solver(prm);

    prm.enter_subsection("Checks");
    checks            = parse_bounds(prm.get("Bounds"));
    max_area_change   = prm.get_double("Maximum area change");
    prm.leave_subsection();

    output = parse_output(prm);

    // Checks that a pattern cannot express: strict positivity and the
    // consistency of entries with each other.
    check_remeshing(remeshing);
    check_material(material);
    check_time_stepping(time, remeshing, solver);
    check_flow_solver(solver);
    check_scene(scene, remeshing, material);
    if (scene.normalised_end_time > 0.)
      time.end_time = scene.normalised_end_time *
                      std::sqrt(scene.block_height / material.gravity);
  }


  namespace
  {
    /// Apply "Section/Subsection/Entry=value" to the handler.
    void
    apply_override(ParameterHandler &prm, const std::string &assignment)
    {
      const auto equals = assignment.find('=');
      const auto slash  = assignment.rfind('/', equals);
      if (equals == std::string::npos || slash == std::string::npos)
        throw InputError("--set '" + assignment +
                         "': expected 'Section/Entry=value', e.g. 'Remeshing/Alpha=1.3'");
      std::vector<std::string> sections;
      std::istringstream       path(assignment.substr(0, slash));
      for (std::string section; std::getline(path, section, '/');)
        sections.push_back(trim(section));
      const std::string entry = trim(assignment.substr(slash + 1, equals - slash - 1));
      const std::string value = trim(assignment.substr(equals + 1));

      unsigned int entered = 0;
      try
        {
          for (const auto &section : sections)
            {
              prm.enter_subsection(section);
              ++entered;
            }
          prm.set(entry, value);
        }
      catch (const ExceptionBase &e)
        {
          for (; entered > 0; --entered)
            prm.leave_subsection();
          throw InputError("--set '" + assignment + "': " + one_line(e));
        }
      for (; entered > 0; --entered)
        prm.leave_subsection();
    }
  } // namespace


  Parameters
  read_parameters(const std::string &filename, const std::vector<std::string> &overrides)
  {
    return read_parameters(std::vector<std::string>{filename}, overrides);
  }



  Parameters
  read_parameters(const std::vector<std::string> &filenames,
                  const std::vector<std::string> &overrides)
  {
    AssertThrow(!filenames.empty(), ExcMessage("no parameter file"));
    ParameterHandler prm;
    Parameters::declare(prm);
    for (const std::string &filename : filenames)
      {
        if (!std::filesystem::is_regular_file(filename))
          throw InputError("cannot open parameter file '" + filename +
                           "': no such file (or not a regular file)");
        if (!std::ifstream(filename))
          throw InputError("cannot read parameter file '" + filename + "'");
        try
          {
            prm.parse_input(filename, "", /*skip_undefined=*/false, /*assert_mandatory=*/false);
          }
        catch (const ExceptionBase &e)
          {
            throw InputError(filename + ": " + one_line(e));
          }
      }

    for (const auto &assignment : overrides)
      apply_override(prm, assignment);

    Parameters parameters;
    try
      {
        parameters.parse(prm);
      }
    catch (const InputError &e)
      {
        throw InputError(filenames.front() + ": " + e.what());
      }
    std::ostringstream text;
    prm.print_parameters(text, ParameterHandler::ShortPRM);
    parameters.effective_parameters = text.str();
    return parameters;
  }


  namespace
  {
    /// "Section/Subsection/Entry" -> value, from .prm text in the form that
    /// ParameterHandler prints (one set per line, no continuation lines).
    std::map<std::string, std::string>
    entries_of(const std::string &prm_text)
    {
      std::map<std::string, std::string> entries;
      std::vector<std::string>           sections;
      std::istringstream                 lines(prm_text);
      for (std::string line; std::getline(lines, line);)
        {
          line = trim(line.substr(0, line.find('#')));
          if (line.rfind("subsection ", 0) == 0)
            sections.push_back(trim(line.substr(11)));
          else if (line == "end" && !sections.empty())
            sections.pop_back();
          else if (line.rfind("set ", 0) == 0 && line.find('=') != std::string::npos)
            {
              std::string path;
              for (const auto &section : sections)
                path += section + "/";
              const auto equals = line.find('=');
              entries[path + trim(line.substr(4, equals - 4))] = trim(line.substr(equals + 1));
            }
        }
      return entries;
    }

    /// Equal as text, or as numbers (1e-3 and 0.001).
    bool
    same_value(const std::string &a, const std::string &b)
    {
      if (a == b)
        return true;
      char        *end_a = nullptr, *end_b = nullptr;
      const double x = std::strtod(a.c_str(), &end_a);
      const double y = std::strtod(b.c_str(), &end_b);
      return !a.empty() && !b.empty() && *end_a == '\0' && *end_b == '\0' && x == y;
    }
  } // namespace


  std::vector<std::string>
  changed_scene_entries(const std::string &before, const std::string &after)
  {
    const std::set<std::string> may_change = {"Scene/Normalised end time",
                                              "Scene/Deposit thickness",
                                              "Remeshing/Maximum particles"};
    const auto old_entries = entries_of(before);
    std::vector<std::string> changed;
    for (const auto &[path, value] : entries_of(after))
      {
        const std::string section = path.substr(0, path.find('/'));
        const bool        defines_scene =
          section == "Scene" || section == "Material" || section == "Remeshing";
        const auto old = old_entries.find(path);
        if (defines_scene && may_change.count(path) == 0 && old != old_entries.end() &&
            !same_value(old->second, value))
          changed.push_back(path + " = " + value + " (was " + old->second + ")");
      }
    return changed;
  }
} // namespace PFEM
