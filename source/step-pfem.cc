// ---------------------------------------------------------------------------
// step-pfem: the particle finite element method, one time step at a time.
//
// The material is a cloud of particles. Every step we
//   1. triangulate the particles and keep the alpha shape,
//   2. rebuild a deal.II simplex mesh from the kept triangles,
//   3. solve the implicit velocity-pressure problem on that mesh,
//   4. move the particles with the new velocity,
//   5. remove particles that crowd and insert particles where the mesh grew,
// and then remesh for the next step. The physics and method are described in
// doc/intro.md; the parameters in doc/parameters.md.
// ---------------------------------------------------------------------------

// @sect3{Include files}
//
// The library provides the pieces; this file tells how they fit together.

#include <deal.II/base/mpi.h>
#include <deal.II/base/timer.h>

#include <deal.II/numerics/data_out.h>

#include <pfem/checkpoint.h>
#include <pfem/csv_writer.h>
#include <pfem/flow_solver.h>
#include <pfem/mesh.h>
#include <pfem/parameters.h>
#include <pfem/remesher.h>
#include <pfem/rheology.h>
#include <pfem/scene.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iomanip>
#include <iostream>
#include <limits>
#include <map>
#include <sstream>
#include <unordered_map>

#include <unistd.h>

namespace PFEM
{
  // @sect3{Checks}
  //
  // A scene may state conditions on its results (Checks/Bounds). They are
  // printed at the end, so that a test's output shows what was asserted.
  // Every name is a summary value: refuse_unknown_checks() saw to that.
  bool
  print_checks(const std::vector<Parameters::Bound>                   &checks,
               const std::vector<std::pair<std::string, std::string>> &rows)
  {
    bool all_passed = true;
    for (const auto &check : checks)
      {
        const auto row = std::find_if(rows.begin(), rows.end(), [&](const auto &r) {
          return r.first == check.name;
        });
        AssertThrow(row != rows.end(), ExcInternalError());
        const double value =
          check.absolute ? std::abs(std::stod(row->second)) : std::stod(row->second);
        const bool passed = check.at_most ? (value <= check.limit) : (value >= check.limit);
        std::cout << std::defaultfloat << std::setprecision(6) << "check "
                  << (check.absolute ? "abs(" + check.name + ")" : check.name)
                  << (check.at_most ? " <= " : " >= ") << check.limit << ": "
                  << (passed ? "yes" : "NO") << std::endl;
        all_passed = all_passed && passed;
      }
    return all_passed;
  }


  // The summary values a condition may name: the rows of summary.csv but the
  // wall time, in their order (write_final_summary() checks that it makes
  // exactly these). The hydrostatic pressure error exists when the block
  // fills the tank (still water); the count of steps accepted at the
  // nonlinear iteration limit when Flow solver/At iteration limit = accept;
  // the count of steps that ended on a chord step with Flow solver/Chord
  // stopping test.
  std::vector<std::string>
  checkable_summary_values(const bool                    still_water,
                           const Parameters::FlowSolver &solver)
  {
    std::vector<std::string> names = {"steps", "final_time_s", "step_cuts", "nonlinear_iterations"};
    if (solver.accept_at_iteration_limit)
      names.emplace_back("steps_at_iteration_limit");
    if (solver.chord_stopping_test)
      names.emplace_back("steps_on_chord");
    for (const char *name : {"remeshes",
                             "particles_final",
                             "material_particles_final",
                             "cells_final",
                             "mesh_nodes_final",
                             "particles_inserted",
                             "particles_removed",
                             "area_initial_m2",
                             "area_final_m2",
                             "area_change_rel",
                             "front_x_m",
                             "l_inf_m",
                             "h_inf_m",
                             "max_velocity_m_s",
                             "kinetic_energy_J_m",
                             "max_displacement_m"})
      names.emplace_back(name);
    if (still_water)
      names.emplace_back("hydrostatic_pressure_error_rel");
    return names;
  }


  // A condition on a value the summary does not have would only fail at the
  // end of the run: refuse it before the run starts.
  void
  refuse_unknown_checks(const Parameters &parameters, const bool still_water)
  {
    const std::vector<Parameters::Bound> &checks = parameters.checks;
    const std::vector<std::string>        names =
      checkable_summary_values(still_water, parameters.solver);
    for (const auto &check : checks)
      if (std::find(names.begin(), names.end(), check.name) == names.end())
        {
          std::string allowed;
          for (const auto &name : names)
            allowed += (allowed.empty() ? "" : ", ") + name;
          throw InputError("Checks/Bounds: '" + check.name +
                           "' is not a summary value of this scene; allowed: " + allowed);
        }
  }


  // @sect3{Command-line options}
  //
  // What the command line says about a run, beyond its parameters.
  struct RunOptions
  {
    bool quiet   = false; ///< no progress lines
    bool restart = false; ///< continue from the checkpoint of the directory
  };


  // @sect3{The PFEMProblem class}
  //
  // The class holds the particles (the only state that survives a step), the
  // mesh and flow solver of the current step, and the output files. The
  // parameters are held by const reference: they are read once in main().
  class PFEMProblem
  {
  public:
    PFEMProblem(const Parameters &parameters, const RunOptions &options);

    /// Runs the scene; returns false if a check of Checks/Bounds failed.
    bool
    run();

  private:
    static constexpr int dim = 2;

    // The time loop's parts, in the order of a step.
    void
    start_run();
    double
    free_time_step() const;
    double
    landing_time_step(const double free_step) const;
    /// Solves the step, cutting dt until it is accepted; counts the cuts.
    FlowSolveReport
    solve_step(unsigned int &cuts);
    void
    accept_step(const FlowSolveReport &report, const bool shortened_to_land);
    bool
    update_mesh();
    void
    write_time_series_row(const FlowSolveReport &report,
                          const unsigned int     cuts_this_step,
                          const unsigned int     inserted_this_step,
                          const unsigned int     removed_this_step,
                          const bool             remeshed);

    void
    remesh(const std::vector<Point<dim>> &triangulated_positions);
    bool
    remesh_due() const;
    /// Remeshing/Remesh interval: the number of whole intervals up to t.
    long
    remesh_intervals_up_to(const double t) const;
    /// Remeshing/Remesh interval: the time left to the next remesh time.
    double
    time_to_next_interval() const;
    /// Whether the particles moved since the mesh was made (a kept mesh).
    bool
    mesh_has_moved() const;
    /// Remeshing/Free-surface alpha: per particle, is it exposed to the
    /// next remesh (empty if the rule is off or there is no mesh yet)?
    std::vector<bool>
    exposed_particles() const;
    /// The sorted ids of the particles the current mesh leaves unexposed.
    std::vector<unsigned int>
    interior_particle_ids() const;
    FlowSolveReport
    solve_flow(const double dt);
    FlowProblem<dim>
    flow_problem(const double dt, const Function<dim> &body_force) const;
    void
    constrain_wall_velocities(const DoFHandler<dim>    &dof_handler,
                              AffineConstraints<double> &constraints) const;
    void
    pass_previous_state();
    bool
    would_invert(const double dt) const;
    void
    remember_edge_velocities();
    /// The ids of the particles at two mesh vertices, smaller first.
    std::pair<unsigned int, unsigned int>
    particle_pair(const unsigned int vertex_a, const unsigned int vertex_b) const;
    double
    stable_time_step() const;
    bool
    flow_is_at_rest() const;
    void
    accumulate_strain(const double dt);
    void
    move_particles(const double dt);
    void
    update_particle_distribution();
    void
    keep_anderson_pairs();
    void
    pass_anderson_pairs();
    void
    merge_close_particles(std::vector<bool> &remove);
    void
    insert_at_large_triangles(const std::vector<bool> &remove);
    void
    remove_cleared_door(std::vector<bool> &remove) const;
    void
    refuse_changed_scene() const;
    double
    seconds_since_start() const;

    struct Deposit
    {
      double              runout         = 0.; ///< l_inf [m]
      double              height         = 0.; ///< h_inf [m]
      double              height_at_wall = 0.; ///< column height at x < 1.5 h [m]
      std::vector<double> surface;             ///< y(x) per column of width h
    };
    Deposit
    measure_deposit() const;
    using SummaryRows = std::vector<std::pair<std::string, std::string>>;
    SummaryRows
    summary_rows(const Deposit &deposit) const;
    void
    write_timing(const double segment_time) const;
    void
    write_profile(const Deposit &deposit) const;
    void
    write_final_particles() const;
    double
    max_particle_speed() const;
    double
    kinetic_energy() const;
    void
    check_area_change() const;
    double
    volume_correction_rate() const;
    double
    area_without_door() const;
    double
    max_displacement() const;
    double
    hydrostatic_pressure_error() const;
    unsigned int
    n_isolated_material() const;

    void
    prepare_output_directory() const;
    void
    open_output_files();
    void
    save_checkpoint();
    void
    load_checkpoint();
    void
    write_vtu();
    void
    print_progress(const FlowSolveReport &report);
    /// Ends an in-place progress line before other output.
    void
    end_progress_line();
    bool
    write_final_summary();

    const Parameters               &parameters;
    const RunOptions                options;
    const double                    h;
    const Tensor<1, dim>            gravity;
    const std::unique_ptr<Rheology> rheology;

    ParticleCloud<dim> particles;
    AlphaShape         alpha_shape;
    ParticleMesh       mesh;
    FlowSolver<dim>    flow_solver;

    // Where the particles were at the last remesh, and whether the flow
    // solver has yet to see that mesh (else it only moved with them).
    std::vector<Point<dim>> position_at_remesh;
    double                  time_of_last_remesh = 0.;
    bool                    mesh_is_new = true;
    /// Anderson across steps: the pairs over a remesh, and the particle id
    /// of each of their vertices.
    AndersonVertexPairs       kept_anderson_pairs;
    std::vector<unsigned int> kept_anderson_pair_ids;

    // Remeshing/Free-surface alpha: the ids of the particles of the current
    // mesh that are not exposed (wet wall particles, and material particles
    // off its free surface), and those of the mesh before it, which the last
    // remesh used. Both sorted.
    std::vector<unsigned int> interior_ids;
    std::vector<unsigned int> interior_ids_at_remesh;

    // Solution of the last step at the mesh vertices.
    std::vector<Tensor<1, dim>> vertex_velocity;
    std::vector<double>         vertex_pressure;

    // Taylor-Hood with carried edge velocities: the velocity at the middle
    // of each edge of the last accepted step, by the ids of its two end
    // particles (smaller first).
    std::map<std::pair<unsigned int, unsigned int>, Tensor<1, dim>> edge_velocity;

    double       time          = 0.;
    double       dt            = 0.;
    unsigned int step          = 0;
    unsigned int step_cuts     = 0;
    unsigned int total_picard  = 0;
    unsigned int steps_at_iteration_limit = 0; // At iteration limit = accept
    unsigned int steps_on_chord = 0; // Chord stopping test
    double       initial_area  = 0.;
    double       last_time_step = 0.; // of the last accepted step
    bool         has_flowed     = false; // some particle reached the rest speed
    double       area_moved    = 0.; // the old mesh at the new positions
    unsigned int inserted      = 0;
    unsigned int removed       = 0;
    unsigned int remeshes      = 0; // after the initial mesh

    CsvWriter                                 time_series;
    std::vector<std::pair<double, std::string>> vtu_records;
    TimerOutput                               timer;
    std::chrono::steady_clock::time_point     start_time;
    double                                    start_simulated_time = 0.;
    double wall_time_before = 0.; // [s] of the segments before a --restart
    unsigned long long time_series_bytes_at_checkpoint = 0;
    const bool progress_in_place = isatty(STDERR_FILENO);
    bool       progress_line_open = false;
  };


  // @sect3{Construction and the initial particles}
  //
  // Gravity points in -y. The rheology is created by name from the
  // parameters; the flow solver only sees the Rheology interface.
  PFEMProblem::PFEMProblem(const Parameters &parameters, const RunOptions &options)
    : parameters(parameters)
    , options(options)
    , h(parameters.remeshing.particle_spacing)
    , gravity(Tensor<1, dim>({0., -parameters.material.gravity}))
    , rheology(create_rheology(parameters.material))
    , flow_solver(parameters.solver, *rheology)
    , timer(MPI_COMM_SELF, std::cout, TimerOutput::never, TimerOutput::wall_times)
  {
    flow_solver.set_timer(timer);
  }


  // @sect3{Steps 1 and 2: alpha shape and mesh}
  //
  // All particles, material and wall, are triangulated; the alpha shape keeps
  // the triangles no larger than alpha h that touch the material. The kept
  // triangles become a deal.II triangulation whose vertices are the
  // particles. Wall-wall boundary edges get the wall boundary id, the rest of
  // the boundary is free surface (traction free, the natural condition).
  //
  // The triangles come from `triangulated_positions`, the vertices from the
  // particles' positions. The two differ only when a continued run rebuilds
  // a mesh that has moved with the particles since it was made.
  void
  PFEMProblem::remesh(const std::vector<Point<dim>> &triangulated_positions)
  {
    {
      TimerOutput::Scope t(timer, "1 Delaunay + alpha shape");
      std::vector<bool> is_wall(particles.size());
      for (unsigned int i = 0; i < particles.size(); ++i)
        is_wall[i] = particles.is_wall(i);
      interior_ids_at_remesh = interior_ids;
      alpha_shape = compute_alpha_shape(triangulated_positions,
                                        is_wall,
                                        parameters.remeshing.alpha,
                                        h,
                                        parameters.remeshing.drop_dry_wall_triangles,
                                        exposed_particles(),
                                        parameters.remeshing.free_surface_alpha);
      interior_ids = interior_particle_ids();
    }
    // Where the particles have not moved enough to change a triangle (a
    // deposit at rest), the new mesh is the last one with moved vertices:
    // moving it gives the same mesh, DoFs and sparsity pattern as a rebuild
    // would, and saves building them.
    {
      TimerOutput::Scope t(timer, "2 triangulation rebuild");
      const bool same_cells = has_same_cells(mesh, particles, alpha_shape);
      if (same_cells)
        move_mesh(particles, mesh);
      else
        build_mesh(particles, alpha_shape, mesh, parameters.remeshing.cell_order);
      mesh_is_new = mesh_is_new || !same_cells;
    }
    position_at_remesh  = triangulated_positions;
    time_of_last_remesh = time;
  }


  // With Remeshing/Free-surface alpha, a triangle made of exposed particles
  // only is held to the smaller radius: where two free surfaces meet (or a
  // jet reaches a dry wall), a Delaunay triangle spans the empty gap between
  // them before the material closes it. Exposed are the material particles
  // on the last mesh's free surface, and all particles in none of its
  // triangles (a dry wall particle, a drop). Nothing is exposed before the
  // first mesh.
  std::vector<bool>
  PFEMProblem::exposed_particles() const
  {
    if (parameters.remeshing.free_surface_alpha == 0. || interior_ids.empty())
      return {};
    std::vector<bool> exposed(particles.size());
    for (unsigned int i = 0; i < particles.size(); ++i)
      exposed[i] = !std::binary_search(interior_ids.begin(), interior_ids.end(), particles.id[i]);
    return exposed;
  }


  std::vector<unsigned int>
  PFEMProblem::interior_particle_ids() const
  {
    if (parameters.remeshing.free_surface_alpha == 0.)
      return {};
    std::vector<bool> interior = alpha_shape.in_mesh;
    for (const auto &edge : alpha_shape.boundary_edges)
      if (edge.kind == BoundaryKind::free_surface)
        for (const unsigned int i : {edge.first, edge.second})
          if (!particles.is_wall(i))
            interior[i] = false;
    std::vector<unsigned int> ids;
    for (unsigned int i = 0; i < particles.size(); ++i)
      if (interior[i])
        ids.push_back(particles.id[i]);
    std::sort(ids.begin(), ids.end());
    return ids;
  }


  // With Remeshing/Remesh displacement = f > 0, the mesh is rebuilt only once
  // some particle (material or wall) has moved f h since the last remesh.
  // In between it is a Lagrangian mesh: its vertices move with the particles
  // and nothing is inserted or removed. f is at most 1/2, so that no
  // particle gets far through a gap of the mesh it does not see.
  //
  // With Remeshing/Remesh interval = T > 0, it is also rebuilt at the times
  // k T, which the steps land on (landing_time_step()); f = 0 then means no
  // other remesh. The remesh times are the same for every time step, so
  // that a sequence of steps sees the same remeshes.
  bool
  PFEMProblem::remesh_due() const
  {
    const double f        = parameters.remeshing.remesh_displacement;
    const double interval = parameters.remeshing.remesh_interval;
    if (position_at_remesh.size() != particles.size())
      return true;
    if (interval > 0. && remesh_intervals_up_to(time) > remesh_intervals_up_to(time_of_last_remesh))
      return true;
    if (f == 0.)
      return interval == 0.;
    const double limit_squared = (f * h) * (f * h);
    for (unsigned int i = 0; i < particles.size(); ++i)
      if ((particles.position[i] - position_at_remesh[i]).norm_square() > limit_squared)
        return true;
    return false;
  }


  // A time that round-off leaves a hair short of k T counts as k T.
  long
  PFEMProblem::remesh_intervals_up_to(const double t) const
  {
    return static_cast<long>(std::floor(t / parameters.remeshing.remesh_interval + 1e-9));
  }


  double
  PFEMProblem::time_to_next_interval() const
  {
    const double interval = parameters.remeshing.remesh_interval;
    return (remesh_intervals_up_to(time) + 1) * interval - time;
  }


  bool
  PFEMProblem::mesh_has_moved() const
  {
    return position_at_remesh != particles.position;
  }


  // @sect3{Step 3: the flow problem on the current mesh}
  //
  // Wall particles are no-slip Dirichlet nodes: every velocity DoF that sits
  // on a wall particle (or, for Taylor-Hood, on an edge between two wall
  // particles) is constrained to the wall's velocity. The previous velocity
  // and pressure come from the particles; the solution goes back to the
  // vertices.
  FlowSolveReport
  PFEMProblem::solve_flow(const double dt)
  {
    const Functions::ConstantFunction<dim> body_force(std::vector<double>{
      parameters.material.density * gravity[0], parameters.material.density * gravity[1]});
    const FlowProblem<dim> problem = flow_problem(dt, body_force);
    {
      TimerOutput::Scope t(timer, "3a DoF + sparsity setup");
      const bool new_mesh = mesh_is_new;
      if (new_mesh)
        flow_solver.setup(mesh.triangulation, problem);
      else
        flow_solver.reuse_mesh(problem);
      mesh_is_new = false;
      pass_previous_state();
      if (new_mesh)
        pass_anderson_pairs();
      kept_anderson_pairs = {};
    }

    const FlowSolveReport report = flow_solver.solve();
    if (report.converged)
      flow_solver.extract_vertex_values(vertex_velocity, vertex_pressure);
    return report;
  }


  // The data of the step's flow problem; `body_force` must outlive it.
  auto
  PFEMProblem::flow_problem(const double dt, const Function<dim> &body_force) const
    -> FlowProblem<dim>
  {
    FlowProblem<dim> problem;
    problem.density      = parameters.material.density;
    problem.bulk_modulus = parameters.material.bulk_modulus;
    problem.time_step    = dt;
    problem.body_force   = &body_force;
    problem.volumetric_strain_rate = volume_correction_rate();
    problem.volume_correction_by_strain_rate =
      parameters.remeshing.volume_correction_by_strain_rate;
    problem.cells_follow_space = parameters.remeshing.cell_order == CellOrder::particles;
    problem.make_constraints = [this](const DoFHandler<dim>    &dof_handler,
                                      AffineConstraints<double> &constraints) {
      constrain_wall_velocities(dof_handler, constraints);
    };
    return problem;
  }


  // Every velocity DoF whose support point is a wall particle, or (P2) the
  // middle of an edge between two wall particles, takes the wall's velocity.
  void
  PFEMProblem::constrain_wall_velocities(const DoFHandler<dim>    &dof_handler,
                                         AffineConstraints<double> &constraints) const
  {
    const FiniteElement<dim>            &fe = dof_handler.get_fe();
    std::vector<types::global_dof_index> dofs(fe.n_dofs_per_cell());
    const auto on_wall = [this](const unsigned int vertex) {
      return particles.is_wall(mesh.particle_of_vertex[vertex]);
    };
    for (const auto &cell : dof_handler.active_cell_iterators())
      {
        // Every constrained support point lies on a wall vertex of its cell.
        bool touches_wall = false;
        for (const unsigned int v : cell->vertex_indices())
          touches_wall |= on_wall(cell->vertex_index(v));
        if (!touches_wall)
          continue;
        cell->get_dof_indices(dofs);
        for (unsigned int i = 0; i < dofs.size(); ++i)
          {
            const auto [component, index] = fe.system_to_component_index(i);
            if (component >= dim)
              continue;
            // Support point on a vertex, or (P2) in the middle of a line.
            unsigned int p, q;
            if (index < cell->n_vertices())
              p = q = mesh.particle_of_vertex[cell->vertex_index(index)];
            else
              {
                const auto line = cell->line(index - cell->n_vertices());
                p = mesh.particle_of_vertex[line->vertex_index(0)];
                q = mesh.particle_of_vertex[line->vertex_index(1)];
              }
            if (particles.is_wall(p) && particles.is_wall(q) &&
                !constraints.is_constrained(dofs[i]))
              {
                constraints.add_line(dofs[i]);
                constraints.set_inhomogeneity(
                  dofs[i],
                  0.5 * (particles.velocity[p][component] +
                         particles.velocity[q][component]));
              }
          }
      }
  }


  // The previous velocity and pressure (and the accumulated strain, where
  // the law uses it) from the particles to the mesh vertices.
  void
  PFEMProblem::pass_previous_state()
  {
    const unsigned int n_vertices = mesh.particle_of_vertex.size();
    vertex_velocity.resize(n_vertices);
    vertex_pressure.resize(n_vertices);
    for (unsigned int v = 0; v < n_vertices; ++v)
      {
        vertex_velocity[v] = particles.velocity[mesh.particle_of_vertex[v]];
        vertex_pressure[v] = particles.pressure[mesh.particle_of_vertex[v]];
      }
    EdgeVelocity<dim> known_edge_velocity;
    if (parameters.solver.carry_edge_velocities)
      known_edge_velocity =
        [this](const unsigned int a, const unsigned int b, Tensor<1, dim> &v) {
          const auto entry = edge_velocity.find(particle_pair(a, b));
          if (entry == edge_velocity.end())
            return false;
          v = entry->second;
          return true;
        };
    flow_solver.set_previous_state(vertex_velocity, vertex_pressure, known_edge_velocity);
    if (rheology->uses_accumulated_strain())
      {
        std::vector<double> vertex_strain(n_vertices);
        for (unsigned int v = 0; v < n_vertices; ++v)
          vertex_strain[v] = particles.accumulated_strain[mesh.particle_of_vertex[v]];
        flow_solver.set_accumulated_strain(vertex_strain);
      }
  }


  // Flow solver/Anderson across steps: the last solve's pairs go with the
  // particles to the next mesh, keyed by particle id (indices change when
  // particles are inserted or removed).
  void
  PFEMProblem::keep_anderson_pairs()
  {
    kept_anderson_pairs = flow_solver.anderson_pairs_at_vertices();
    if (kept_anderson_pairs.empty())
      return;
    kept_anderson_pair_ids.resize(mesh.particle_of_vertex.size());
    for (unsigned int v = 0; v < mesh.particle_of_vertex.size(); ++v)
      kept_anderson_pair_ids[v] = particles.id[mesh.particle_of_vertex[v]];
  }


  void
  PFEMProblem::pass_anderson_pairs()
  {
    if (kept_anderson_pairs.empty())
      return;
    std::unordered_map<unsigned int, unsigned int> old_vertex_of_id;
    for (unsigned int v = 0; v < kept_anderson_pair_ids.size(); ++v)
      old_vertex_of_id[kept_anderson_pair_ids[v]] = v;
    constexpr unsigned int n_components = dim + 1;
    const unsigned int     n_vertices   = mesh.particle_of_vertex.size();
    const auto             to_new_mesh  = [&](const std::vector<double> &old_values) {
      std::vector<double> values(n_vertices * n_components, 0.);
      for (unsigned int v = 0; v < n_vertices; ++v)
        {
          const auto old = old_vertex_of_id.find(particles.id[mesh.particle_of_vertex[v]]);
          if (old != old_vertex_of_id.end())
            std::copy_n(&old_values[old->second * n_components],
                        n_components,
                        &values[v * n_components]);
        }
      return values;
    };
    AndersonVertexPairs pairs = std::move(kept_anderson_pairs);
    for (auto &difference : pairs.residual_differences)
      difference = to_new_mesh(difference);
    for (auto &difference : pairs.image_differences)
      difference = to_new_mesh(difference);
    flow_solver.set_anderson_pairs_at_vertices(pairs);
  }


  // The accepted step's mid-edge velocities, for the next step's v_n (the
  // mesh and the particle indices are still those of the solve).
  void
  PFEMProblem::remember_edge_velocities()
  {
    edge_velocity.clear();
    if (parameters.solver.carry_edge_velocities)
      for (const auto &[vertices, velocity] : flow_solver.edge_velocities())
        edge_velocity[particle_pair(vertices[0], vertices[1])] = velocity;
  }


  std::pair<unsigned int, unsigned int>
  PFEMProblem::particle_pair(const unsigned int vertex_a, const unsigned int vertex_b) const
  {
    const unsigned int a = particles.id[mesh.particle_of_vertex[vertex_a]];
    const unsigned int b = particles.id[mesh.particle_of_vertex[vertex_b]];
    return std::minmax(a, b);
  }


  // An element "inverts" if moving its vertices by dt v turns its orientation.
  // The step is then too long for the mesh and is cut.
  bool
  PFEMProblem::would_invert(const double dt) const
  {
    for (const auto &cell : mesh.triangulation.active_cell_iterators())
      {
        std::array<Point<dim>, 3> x;
        for (unsigned int v = 0; v < 3; ++v)
          x[v] = cell->vertex(v) + dt * vertex_velocity[cell->vertex_index(v)];
        if (signed_area(x[0], x[1], x[2]) * cell->measure() <= 0.)
          return true;
      }
    return false;
  }


  // dt = min(dt_max, C h / |v|_max): no particle moves more than a fraction C
  // of the spacing in one step. Once the flow has come to rest, the bound
  // dt_max may be the larger one of `Maximum time step at rest`: a deposit
  // at rest only creeps, and its steps cost more nonlinear iterations than
  // those of the flow (the relative test meets a creep that changes little).
  double
  PFEMProblem::stable_time_step() const
  {
    const double v_max  = max_particle_speed();
    const double dt_max = flow_is_at_rest() ? parameters.time.rest_time_step :
                                              parameters.time.max_time_step;
    return (v_max > 0.) ?
             std::min(dt_max, parameters.time.courant_number * h / v_max) :
             dt_max;
  }


  // At rest: the material has flowed (a column at rest from the start keeps
  // dt_max) and no particle is faster than the rest speed now, but for the
  // few that the moving fraction allows: on some deposits one particle at
  // the free surface by the wall creeps on above the rest speed.
  bool
  PFEMProblem::flow_is_at_rest() const
  {
    if (parameters.time.rest_time_step == 0. || !has_flowed)
      return false;
    const auto allowed = static_cast<unsigned int>(
      std::ceil(parameters.time.rest_moving_fraction * particles.n_material()));
    unsigned int faster = 0;
    for (unsigned int i = 0; i < particles.size(); ++i)
      if (particles.velocity[i].norm() >= parameters.time.rest_speed && ++faster > allowed)
        return false;
    return true;
  }


  // @sect3{Step 4: moving the particles}
  //
  // A law with dilatancy reads the accumulated deviatoric shear strain of
  // the particles: each particle adds dt times the effective strain rate at
  // its vertex (the area-weighted mean of the cells around it).
  void
  PFEMProblem::accumulate_strain(const double dt)
  {
    Vector<float> cell_rate, cell_viscosity, cell_friction;
    flow_solver.cell_rheology_fields(cell_rate, cell_viscosity, cell_friction);
    std::vector<double> rate_integral(mesh.particle_of_vertex.size(), 0.);
    std::vector<double> area(mesh.particle_of_vertex.size(), 0.);
    for (const auto &cell : mesh.triangulation.active_cell_iterators())
      for (const unsigned int v : cell->vertex_indices())
        {
          rate_integral[cell->vertex_index(v)] +=
            cell->measure() * cell_rate[cell->active_cell_index()];
          area[cell->vertex_index(v)] += cell->measure();
        }
    for (unsigned int v = 0; v < area.size(); ++v)
      if (area[v] > 0.)
        particles.accumulated_strain[mesh.particle_of_vertex[v]] +=
          dt * rate_integral[v] / area[v];
  }



  // Particles in the mesh take the velocity and pressure of their vertex and
  // move with it. Isolated material particles fly ballistically under
  // gravity. Wall particles move with their prescribed velocity: zero, but
  // for a lifted door.
  void
  PFEMProblem::move_particles(const double dt)
  {
    TimerOutput::Scope t(timer, "4a particle update");
    for (unsigned int i = 0; i < particles.size(); ++i)
      {
        if (particles.is_wall(i))
          {
            particles.position[i] += dt * particles.velocity[i];
            continue;
          }
        const unsigned int v = mesh.vertex_of_particle[i];
        if (v != numbers::invalid_unsigned_int)
          {
            particles.velocity[i] = vertex_velocity[v];
            particles.pressure[i] = vertex_pressure[v];
          }
        else
          {
            particles.velocity[i] += dt * gravity;
            particles.pressure[i] = 0.;
          }
        particles.position[i] += dt * particles.velocity[i];
      }
    area_moved = total_area(alpha_shape.triangles, particles.position);
  }


  // @sect3{Step 5: keeping the particle distribution usable}
  //
  // Two material particles closer than a fraction of h (they share a kept
  // edge) are merged into one at their midpoint, with the mean state. A kept
  // triangle whose circumradius grew beyond the insertion radius gets a new
  // particle at its centroid, with the state interpolated there (the mean of
  // its vertices). Both criteria are geometric, as in the publication.
  // More particles than Remeshing/Maximum particles stop the run.
  void
  PFEMProblem::update_particle_distribution()
  {
    TimerOutput::Scope t(timer, "4b particle insertion/removal");
    const unsigned int n_old = particles.size();
    std::vector<bool>  remove(n_old, false);
    merge_close_particles(remove);
    insert_at_large_triangles(remove);
    if (parameters.scene.door_speed > 0.)
      remove_cleared_door(remove);

    remove.resize(particles.size(), false);
    particles.remove(remove);
    if (particles.size() > parameters.remeshing.max_particles)
      {
        std::ostringstream message;
        message << "step " << step << " at t = " << time << " s: particle insertion gave "
                << particles.size() << " particles, more than Remeshing/Maximum particles = "
                << parameters.remeshing.max_particles << "; stopping";
        throw NumericalFailure(message.str());
      }
  }


  // The second particle of a close pair is marked in `remove`; the first
  // takes the pair's mean state. A particle takes part in one merge only.
  void
  PFEMProblem::merge_close_particles(std::vector<bool> &remove)
  {
    const double r_remove = parameters.remeshing.removal_distance * h;
    for (const auto &t : alpha_shape.triangles)
      for (unsigned int e = 0; e < 3; ++e)
        {
          const unsigned int a = t[e], b = t[(e + 1) % 3];
          if (a > b || particles.is_wall(a) || particles.is_wall(b) || remove[a] ||
              remove[b])
            continue;
          if (particles.position[a].distance(particles.position[b]) < r_remove)
            {
              particles.position[a] = 0.5 * (particles.position[a] + particles.position[b]);
              particles.initial_position[a] =
                0.5 * (particles.initial_position[a] + particles.initial_position[b]);
              particles.velocity[a] = 0.5 * (particles.velocity[a] + particles.velocity[b]);
              particles.pressure[a] = 0.5 * (particles.pressure[a] + particles.pressure[b]);
              particles.accumulated_strain[a] =
                0.5 * (particles.accumulated_strain[a] + particles.accumulated_strain[b]);
              remove[b] = true;
              ++removed;
            }
        }
  }


  // New particles are appended after the old ones; triangles with a vertex
  // marked for removal get none.
  void
  PFEMProblem::insert_at_large_triangles(const std::vector<bool> &remove)
  {
    const double r_remove = parameters.remeshing.removal_distance * h;
    const double r_insert = parameters.remeshing.insertion_radius * h;
    for (const auto &t : alpha_shape.triangles)
      {
        if (remove[t[0]] || remove[t[1]] || remove[t[2]])
          continue;
        const Point<dim> &x0 = particles.position[t[0]];
        const Point<dim> &x1 = particles.position[t[1]];
        const Point<dim> &x2 = particles.position[t[2]];
        if (circumradius(x0, x1, x2) <= r_insert)
          continue;
        const Point<dim> centroid((x0[0] + x1[0] + x2[0]) / 3., (x0[1] + x1[1] + x2[1]) / 3.);
        // A centroid that would crowd a vertex (a sliver) is not used.
        if (std::min({centroid.distance(x0), centroid.distance(x1), centroid.distance(x2)}) <
            r_remove)
          continue;
        Tensor<1, dim> v;
        double         p = 0., strain = 0.;
        for (const unsigned int i : t)
          {
            v += particles.velocity[i] / 3.;
            p += particles.pressure[i] / 3.;
            strain += particles.accumulated_strain[i] / 3.;
          }
        particles.add(centroid, ParticleKind::material, v, p, strain);
        ++inserted;
      }
  }


  // A lifted door is removed once its lowest particle clears the material
  // by h. Only the particles before this step's insertions are looked at
  // (`remove` has one entry for each).
  void
  PFEMProblem::remove_cleared_door(std::vector<bool> &remove) const
  {
    const unsigned int n_old       = remove.size();
    double             material_top = 0., door_bottom = std::numeric_limits<double>::max();
    for (unsigned int i = 0; i < n_old; ++i)
      if (particles.is_moving_wall(i))
        door_bottom = std::min(door_bottom, particles.position[i][1]);
      else if (!particles.is_wall(i))
        material_top = std::max(material_top, particles.position[i][1]);
    if (door_bottom > material_top + h) // also false if there is no door left
      for (unsigned int i = 0; i < n_old; ++i)
        remove[i] = remove[i] || particles.is_moving_wall(i);
  }


  // @sect3{Measures of the scene}
  //
  // @sect4{The deposit}
  //
  // The deposit is the main body of the alpha shape, the body with the most
  // triangles: isolated particles and detached droplets are ignored. Its
  // surface y(x) is the highest main-body particle in each column of width h.
  // The runout is the rightmost main-body particle where the deposit is at
  // least Scene/Deposit thickness thick; the height its highest point.
  PFEMProblem::Deposit
  PFEMProblem::measure_deposit() const
  {
    Deposit deposit;
    const unsigned int n_bins =
      static_cast<unsigned int>(std::ceil(parameters.scene.tank_width / h)) + 2;
    deposit.surface.assign(n_bins, -std::numeric_limits<double>::max());
    if (alpha_shape.n_bodies == 0)
      return deposit;

    std::vector<unsigned int> triangles_per_body(alpha_shape.n_bodies, 0);
    for (const unsigned int b : alpha_shape.body)
      ++triangles_per_body[b];
    const unsigned int main_body =
      std::max_element(triangles_per_body.begin(), triangles_per_body.end()) -
      triangles_per_body.begin();
    std::vector<bool> in_main_body(particles.size(), false);
    for (unsigned int t = 0; t < alpha_shape.triangles.size(); ++t)
      if (alpha_shape.body[t] == main_body)
        for (const unsigned int i : alpha_shape.triangles[t])
          in_main_body[i] = !particles.is_wall(i);

    auto bin_of = [&](const double x) {
      return std::min(n_bins - 1,
                      static_cast<unsigned int>(std::max(0., std::floor(x / h + 0.5))));
    };
    for (unsigned int i = 0; i < particles.size(); ++i)
      if (in_main_body[i])
        {
          double &top = deposit.surface[bin_of(particles.position[i][0])];
          top         = std::max(top, particles.position[i][1]);
          deposit.height = std::max(deposit.height, particles.position[i][1]);
        }
    for (unsigned int i = 0; i < particles.size(); ++i)
      if (in_main_body[i] && deposit.surface[bin_of(particles.position[i][0])] >=
                               parameters.scene.deposit_thickness)
        deposit.runout = std::max(deposit.runout, particles.position[i][0]);
    deposit.height_at_wall = std::max({0., deposit.surface[0], deposit.surface[1]});
    return deposit;
  }


  void
  PFEMProblem::write_profile(const Deposit &deposit) const
  {
    CsvWriter profile;
    profile.open(parameters.output.directory + "/profile.csv", {"x_m", "y_m"});
    for (unsigned int b = 0; b < deposit.surface.size(); ++b)
      if (deposit.surface[b] > -std::numeric_limits<double>::max())
        profile.write_row({b * h, deposit.surface[b]});
    profile.finish();
  }


  // The material particles at the end, by id, with where each started (or
  // was inserted). A particle keeps its id through the run, so two runs of
  // a scene can be compared particle by particle (contrib/convergence_orders.py
  // does, for the time step).
  void
  PFEMProblem::write_final_particles() const
  {
    CsvWriter file;
    file.open(parameters.output.directory + "/particles.csv",
              {"id", "x0_m", "y0_m", "x_m", "y_m", "u_m_s", "v_m_s", "pressure_Pa"});
    for (unsigned int i = 0; i < particles.size(); ++i)
      if (!particles.is_wall(i))
        file.write_row({double(particles.id[i]),
                        particles.initial_position[i][0],
                        particles.initial_position[i][1],
                        particles.position[i][0],
                        particles.position[i][1],
                        particles.velocity[i][0],
                        particles.velocity[i][1],
                        particles.pressure[i]});
    file.finish();
  }


  // The largest distance of a material particle from where it started (or
  // was inserted): the creep of a column that should stay at rest.
  double
  PFEMProblem::max_displacement() const
  {
    double d = 0.;
    for (unsigned int i = 0; i < particles.size(); ++i)
      if (!particles.is_wall(i))
        d = std::max(d, particles.position[i].distance(particles.initial_position[i]));
    return d;
  }


  unsigned int
  PFEMProblem::n_isolated_material() const
  {
    unsigned int n = 0;
    for (unsigned int i = 0; i < particles.size(); ++i)
      n += (!particles.is_wall(i) && !alpha_shape.in_mesh[i]);
    return n;
  }


  double
  PFEMProblem::max_particle_speed() const
  {
    double v_max = 0.;
    for (unsigned int i = 0; i < particles.size(); ++i)
      v_max = std::max(v_max, particles.velocity[i].norm());
    return v_max;
  }


  // Kinetic energy per unit thickness, with the particle area h^2 as mass
  // weight (exact for the initial grid).
  double
  PFEMProblem::kinetic_energy() const
  {
    double energy = 0.;
    for (unsigned int i = 0; i < particles.size(); ++i)
      if (!particles.is_wall(i))
        energy += 0.5 * parameters.material.density * h * h *
                  particles.velocity[i].norm_square();
    return energy;
  }


  // The first mesh of a scene with a lifted door also covers the strip
  // between the column and the door. The strip goes with the door, so the
  // area the volume change refers to leaves out the cells at the door.
  double
  PFEMProblem::area_without_door() const
  {
    double area = 0.;
    for (const auto &cell : mesh.triangulation.active_cell_iterators())
      {
        bool at_door = false;
        for (const unsigned int v : cell->vertex_indices())
          at_door = at_door ||
                    particles.is_moving_wall(mesh.particle_of_vertex[cell->vertex_index(v)]);
        if (!at_door)
          area += cell->measure();
      }
    return area;
  }



  // The volume correction (Remeshing/Volume correction time T > 0): the
  // remeshing adds area where the alpha shape closes gaps at the free
  // surface and removes it where it opens them. The mass equation then
  // imposes a mean div v = -(A/A_0 - 1)/T, which returns that area over
  // about T (the flow solver shares it out as Volume correction weighting
  // says); A leaves out the cells at a lifted door, as the area change of
  // summary.csv does.
  double
  PFEMProblem::volume_correction_rate() const
  {
    const double T = parameters.remeshing.volume_correction_time;
    if (T == 0.)
      return 0.;
    return -(area_without_door() / initial_area - 1.) / T;
  }



  // Quasi-incompressible material keeps its area; a large change means the
  // solution broke down (particles flung apart, an alpha shape spanning the
  // gaps), and the results after it mean nothing.
  void
  PFEMProblem::check_area_change() const
  {
    const double change = mesh.area / initial_area - 1.;
    if (parameters.max_area_change > 0. && std::abs(change) > parameters.max_area_change)
      {
        std::ostringstream message;
        message << "step " << step << " at t = " << time << " s: the area changed by "
                << 100. * change << "% since the start, more than Checks/Maximum area change = "
                << parameters.max_area_change << "; the solution is unstable; stopping";
        throw NumericalFailure(message.str());
      }
  }


  // For still water: the largest deviation of the particle pressures from
  // rho g (H - y), H the highest material particle, relative to rho g H.
  double
  PFEMProblem::hydrostatic_pressure_error() const
  {
    double top = 0.;
    for (unsigned int i = 0; i < particles.size(); ++i)
      if (!particles.is_wall(i))
        top = std::max(top, particles.position[i][1]);
    const double rho_g = parameters.material.density * parameters.material.gravity;
    double       error = 0.;
    for (unsigned int i = 0; i < particles.size(); ++i)
      if (!particles.is_wall(i))
        error = std::max(error,
                         std::abs(particles.pressure[i] -
                                  rho_g * (top - particles.position[i][1])));
    return error / (rho_g * top);
  }


  // @sect3{Output}
  //
  // time_series.csv gets one row per step; summary.csv is written at the end;
  // ParaView files every few steps, with a .pvd index of their times.
  namespace
  {
    /// The files a run writes into its output directory.
    bool
    is_result_file(const std::string &name)
    {
      for (const char *result : {"time_series.csv", "time_series.csv.part", "summary.csv",
                                 "profile.csv", "particles.csv", "timing.csv",
                                 "checkpoint.bin", "solution.pvd",
                                 "parameters.prm"})
        if (name == result)
          return true;
      return name.rfind("solution-", 0) == 0 && name.size() > 4 &&
             name.substr(name.size() - 4) == ".vtu";
    }
  } // namespace


  // A directory that holds another run's results is not mixed into: the run
  // refuses to start unless told to overwrite (its old results are then
  // removed) or to restart (continue them).
  void
  PFEMProblem::prepare_output_directory() const
  {
    namespace fs = std::filesystem;
    const std::string &directory = parameters.output.directory;
    std::error_code    error;
    fs::create_directories(directory, error);
    if (error || !fs::is_directory(directory))
      throw InputError("Output/Directory: cannot create '" + directory +
                       "': " + (error ? error.message() : "not a directory"));
    if (access(directory.c_str(), W_OK) != 0)
      throw InputError("Output/Directory: '" + directory + "' is not writable");
    if (options.restart)
      return;

    std::vector<fs::path> old_results;
    for (const auto &entry : fs::directory_iterator(directory, error))
      if (is_result_file(entry.path().filename().string()))
        old_results.push_back(entry.path());
    if (!old_results.empty() && !parameters.output.overwrite)
      throw InputError("Output/Directory: '" + directory +
                       "' holds the results of another run; choose another "
                       "directory, or pass --overwrite (Output/Overwrite = true) "
                       "to replace them, or --restart to continue them");
    for (const auto &file : old_results)
      fs::remove(file, error);
  }


  void
  PFEMProblem::open_output_files()
  {
    prepare_output_directory();
    const std::vector<std::string> columns =
                     {"step",
                      "time_s",
                      "dt_s",
                      "particles",
                      "cells",
                      "area_before_remesh_m2",
                      "area_after_remesh_m2",
                      "max_velocity_m_s",
                      "kinetic_energy_J_m",
                      "nonlinear_iterations",
                      "step_cuts",
                      "inserted",
                      "removed",
                      "isolated",
                      "front_x_m",
                      "height_at_wall_m",
                      "remeshed",
                      "linear_iterations"};
    const std::string file = parameters.output.directory + "/time_series.csv";
    if (options.restart)
      {
        refuse_changed_scene();
        std::filesystem::remove(parameters.output.directory + "/summary.csv");
        time_series.reopen(file, columns, time_series_bytes_at_checkpoint);
      }
    else
      time_series.open(file, columns);

    // The parameters as used, to repeat the run or plot its results.
    write_atomically(parameters.output.directory + "/parameters.prm", [&](std::ostream &out) {
      out << "# The parameters of this run, as step-pfem used them (run it "
             "again with\n# step-pfem parameters.prm --overwrite).\n"
          << parameters.effective_parameters;
    });
  }


  // Wall time of this process's part of the run (a run continued with
  // --restart adds the time of its earlier parts, from the checkpoint).
  double
  PFEMProblem::seconds_since_start() const
  {
    return std::chrono::duration<double>(std::chrono::steady_clock::now() - start_time).count();
  }


  // A continued run must simulate what the run it continues simulated: its
  // parameters.prm (written when it started) and this run's parameters must
  // agree on the scene, the material and the remeshing. Numerical and output
  // settings, the end time and the deposit measurement may change.
  void
  PFEMProblem::refuse_changed_scene() const
  {
    std::ifstream file(parameters.output.directory + "/parameters.prm");
    if (!file)
      return;
    std::ostringstream before;
    before << file.rdbuf();
    const std::vector<std::string> changed =
      changed_scene_entries(before.str(), parameters.effective_parameters);
    if (changed.empty())
      return;
    const std::string what =
      changed.size() == 1 ?
        changed.front() + " differs" :
        changed.front() + " and " + std::to_string(changed.size() - 1) + " more entries differ";
    throw InputError("--restart: " + what +
                     " from the run being continued; Scene (but its end time and "
                     "Deposit thickness), Material and Remeshing must stay as they were");
  }


  // @sect3{Checkpoints}
  //
  // The particles are the only state that survives a step, so a checkpoint
  // holds them, the clock and the counters. A continued run rebuilds the mesh
  // from them exactly as the uninterrupted run did, and gives the same
  // results.
  void
  PFEMProblem::save_checkpoint()
  {
    RunState state;
    state.time              = time;
    state.step              = step;
    state.step_cuts         = step_cuts;
    state.total_picard      = total_picard;
    state.steps_at_iteration_limit = steps_at_iteration_limit;
    state.steps_on_chord    = steps_on_chord;
    state.inserted          = inserted;
    state.removed           = removed;
    state.remeshes          = remeshes;
    state.initial_area      = initial_area;
    state.last_time_step    = last_time_step;
    state.has_flowed        = has_flowed;
    state.wall_time         = wall_time_before + seconds_since_start();
    state.time_series_bytes = time_series.size();
    state.vtu_records       = vtu_records;
    for (const auto &[ids, velocity] : edge_velocity)
      {
        state.edge_particle_ids.insert(state.edge_particle_ids.end(), {ids.first, ids.second});
        for (unsigned int c = 0; c < dim; ++c)
          state.edge_velocities.push_back(velocity[c]);
      }
    if (mesh_has_moved())
      for (const Point<dim> &x : position_at_remesh)
        for (unsigned int c = 0; c < dim; ++c)
          state.position_at_remesh.push_back(x[c]);
    state.interior_ids_at_remesh = interior_ids_at_remesh;
    PFEM::save_checkpoint(parameters.output.directory + "/checkpoint.bin", state, particles);
  }


  void
  PFEMProblem::load_checkpoint()
  {
    RunState state;
    PFEM::load_checkpoint(parameters.output.directory + "/checkpoint.bin", state, particles);
    time                            = state.time;
    step                            = state.step;
    step_cuts                       = state.step_cuts;
    total_picard                    = state.total_picard;
    steps_at_iteration_limit        = state.steps_at_iteration_limit;
    steps_on_chord                  = state.steps_on_chord;
    inserted                        = state.inserted;
    removed                         = state.removed;
    remeshes                        = state.remeshes;
    initial_area                    = state.initial_area;
    last_time_step                  = state.last_time_step;
    has_flowed                      = state.has_flowed;
    wall_time_before                = state.wall_time;
    time_series_bytes_at_checkpoint = state.time_series_bytes;
    vtu_records                     = state.vtu_records;
    interior_ids                    = state.interior_ids_at_remesh;
    edge_velocity.clear();
    const std::size_t n_edges = state.edge_particle_ids.size() / 2;
    if (state.edge_particle_ids.size() != 2 * n_edges ||
        state.edge_velocities.size() != dim * n_edges)
      throw InputError("--restart: corrupt checkpoint (edge velocities)");
    for (std::size_t e = 0; e < n_edges; ++e)
      {
        Tensor<1, dim> velocity;
        for (unsigned int c = 0; c < dim; ++c)
          velocity[c] = state.edge_velocities[dim * e + c];
        edge_velocity[{state.edge_particle_ids[2 * e], state.edge_particle_ids[2 * e + 1]}] =
          velocity;
      }
    position_at_remesh.clear();
    if (!state.position_at_remesh.empty())
      {
        if (state.position_at_remesh.size() != dim * particles.size())
          throw InputError("--restart: corrupt checkpoint (positions at the last remesh)");
        for (unsigned int i = 0; i < particles.size(); ++i)
          position_at_remesh.emplace_back(state.position_at_remesh[dim * i],
                                          state.position_at_remesh[dim * i + 1]);
      }
  }


  void
  PFEMProblem::write_vtu()
  {
    TimerOutput::Scope t(timer, "5 output");
    Vector<float> strain_rate, viscosity, friction;
    flow_solver.cell_rheology_fields(strain_rate, viscosity, friction);

    std::vector<std::string> names(dim, "velocity");
    names.emplace_back("pressure");
    std::vector<DataComponentInterpretation::DataComponentInterpretation> interpretation(
      dim, DataComponentInterpretation::component_is_part_of_vector);
    interpretation.push_back(DataComponentInterpretation::component_is_scalar);

    const Vector<double> solution = flow_solver.solution_vector();
    DataOut<dim>         data_out;
    data_out.attach_dof_handler(flow_solver.get_dof_handler());
    data_out.add_data_vector(solution, names, DataOut<dim>::type_dof_data, interpretation);
    data_out.add_data_vector(strain_rate, "strain_rate");
    data_out.add_data_vector(viscosity, "viscosity");
    data_out.add_data_vector(friction, "friction_b1");
    data_out.build_patches(flow_solver.get_mapping());
    // zlib's best compression is the default; fast compression writes the
    // same data several times faster (measured, doc/benchmarks.md).
    DataOutBase::VtkFlags flags;
    flags.compression_level = DataOutBase::VtkFlags::ZlibCompressionLevel::best_speed;
    data_out.set_flags(flags);

    std::ostringstream name;
    name << "solution-" << std::setw(5) << std::setfill('0') << step << ".vtu";
    const std::string directory = parameters.output.directory + "/";
    write_atomically(directory + name.str(),
                     [&](std::ostream &file) { data_out.write_vtu(file); });

    vtu_records.emplace_back(time, name.str());
    write_atomically(directory + "solution.pvd", [&](std::ostream &pvd) {
      DataOutBase::write_pvd_record(pvd, vtu_records);
    });
  }


  namespace
  {
    /// A value of summary.csv or timing.csv: 8 significant digits.
    std::string
    summary_number(const double value)
    {
      std::ostringstream text;
      text << std::setprecision(8) << value;
      return text.str();
    }


    std::string
    format_duration(const double seconds)
    {
      if (!std::isfinite(seconds))
        return "?";
      const long         s = std::lround(seconds);
      std::ostringstream text;
      if (s >= 3600)
        text << s / 3600 << "h" << std::setw(2) << std::setfill('0') << (s % 3600) / 60 << "m";
      else if (s >= 60)
        text << s / 60 << "m" << std::setw(2) << std::setfill('0') << s % 60 << "s";
      else
        text << s << "s";
      return text.str();
    }
  } // namespace


  // One line per reporting interval on stderr (stdout keeps the results and
  // stays deterministic): time, t/tau_c for a column, step, dt, nonlinear
  // iterations, particles, and the remaining wall time at the mean rate so
  // far. On a terminal the line is rewritten in place.
  void
  PFEMProblem::print_progress(const FlowSolveReport &report)
  {
    if (options.quiet)
      return;
    const double elapsed   = seconds_since_start();
    const double end_time  = parameters.time.end_time;
    const double remaining = elapsed * (end_time - time) / (time - start_simulated_time);

    std::ostringstream line;
    line << "step " << step << "  t = " << std::fixed << std::setprecision(4) << time << " s";
    if (parameters.scene.normalised_end_time > 0.)
      line << " (t/tau_c " << std::setprecision(2)
           << time / std::sqrt(parameters.scene.block_height / parameters.material.gravity)
           << ")";
    line << "  dt " << std::scientific << std::setprecision(2) << dt << "  iterations "
         << report.nonlinear_iterations << "  particles " << particles.size() << "  |v|max "
         << max_particle_speed() << "  ETA " << format_duration(remaining);
    if (progress_in_place)
      {
        std::cerr << '\r' << line.str() << "\033[K" << std::flush;
        progress_line_open = true;
      }
    else
      std::cerr << line.str() << std::endl;
  }


  void
  PFEMProblem::end_progress_line()
  {
    if (progress_line_open)
      std::cerr << std::endl;
    progress_line_open = false;
  }


  bool
  PFEMProblem::write_final_summary()
  {
    const double segment_time = seconds_since_start();

    // Everything but the wall time is also printed, for the tests.
    end_progress_line();
    time_series.finish();
    const Deposit deposit = measure_deposit();
    SummaryRows   rows    = summary_rows(deposit);
    std::cout << "summary" << std::endl;
    for (const auto &[name, value] : rows)
      std::cout << "  " << name << " = " << value << std::endl;

    write_profile(deposit);
    write_final_particles();
    if (const unsigned long fallbacks = flow_solver.single_precision_fallbacks())
      std::cout << "note: on " << fallbacks
                << " meshes a solve of Supernodal_LDLT_single did not refine to Flow "
                   "solver/Direct backward error; it and the mesh's later solves used the "
                   "double-precision factor"
                << std::endl;
    if (parameters.solver.anderson_across_steps)
      std::cout << "note: in " << flow_solver.anderson_carry_fallbacks()
                << " solves the Anderson pairs of earlier steps made the first iterate worse; "
                   "they went back to it"
                << std::endl;
    const bool checks_passed = print_checks(parameters.checks, rows);

    rows.emplace_back("wall_time_s", summary_number(wall_time_before + segment_time));
    write_summary(parameters.output.directory + "/summary.csv", rows);
    if (parameters.output.timing)
      write_timing(segment_time);
    return checks_passed;
  }


  // The summary values, named and ordered by checkable_summary_values(). The
  // front of a dam break and the runout of a collapse are the same measure.
  PFEMProblem::SummaryRows
  PFEMProblem::summary_rows(const Deposit &deposit) const
  {
    const auto number = summary_number;
    const std::map<std::string, std::function<std::string()>> value_of = {
      {"steps", [&] { return std::to_string(step); }},
      {"final_time_s", [&] { return number(time); }},
      {"step_cuts", [&] { return std::to_string(step_cuts); }},
      {"nonlinear_iterations", [&] { return std::to_string(total_picard); }},
      {"steps_at_iteration_limit", [&] { return std::to_string(steps_at_iteration_limit); }},
      {"steps_on_chord", [&] { return std::to_string(steps_on_chord); }},
      {"remeshes", [&] { return std::to_string(remeshes); }},
      {"particles_final", [&] { return std::to_string(particles.size()); }},
      {"material_particles_final", [&] { return std::to_string(particles.n_material()); }},
      {"cells_final", [&] { return std::to_string(mesh.triangulation.n_active_cells()); }},
      {"mesh_nodes_final", [&] { return std::to_string(mesh.triangulation.n_used_vertices()); }},
      {"particles_inserted", [&] { return std::to_string(inserted); }},
      {"particles_removed", [&] { return std::to_string(removed); }},
      {"area_initial_m2", [&] { return number(initial_area); }},
      {"area_final_m2", [&] { return number(mesh.area); }},
      {"area_change_rel", [&] { return number(mesh.area / initial_area - 1.); }},
      {"front_x_m", [&] { return number(deposit.runout); }},
      {"l_inf_m", [&] { return number(deposit.runout); }},
      {"h_inf_m", [&] { return number(deposit.height); }},
      {"max_velocity_m_s", [&] { return number(max_particle_speed()); }},
      {"kinetic_energy_J_m", [&] { return number(kinetic_energy()); }},
      {"max_displacement_m", [&] { return number(max_displacement()); }},
      {"hydrostatic_pressure_error_rel", [&] { return number(hydrostatic_pressure_error()); }}};
    SummaryRows rows;
    for (const std::string &name :
         checkable_summary_values(block_fills_tank(parameters.scene, h), parameters.solver))
      rows.emplace_back(name, value_of.at(name)());
    return rows;
  }


  // Output/Timing: the wall time of each phase of this run (or of this
  // continued part of it) in timing.csv.
  void
  PFEMProblem::write_timing(const double segment_time) const
  {
    SummaryRows timing;
    for (const auto &[section, seconds] : timer.get_summary_data(TimerOutput::total_wall_time))
      timing.emplace_back(section, summary_number(seconds));
    timing.emplace_back("total", summary_number(segment_time));
    write_summary(parameters.output.directory + "/timing.csv", timing);
  }


  // @sect3{The time loop}
  //
  // A step solves on the mesh of time t, moves the particles to t + dt,
  // repairs the particle distribution and remeshes for the next step. If the
  // nonlinear solve fails or the step would invert an element, the step is
  // halved and retried (or the run stops, as the parameters say).
  bool
  PFEMProblem::run()
  {
    start_time = std::chrono::steady_clock::now();
    start_run();

    const double       end_time       = parameters.time.end_time;
    const unsigned int last_step      = parameters.time.max_steps > 0 ?
                                          parameters.time.max_steps :
                                          std::numeric_limits<unsigned int>::max();
    const unsigned int checkpoint_every = parameters.output.checkpoint_interval;
    while (time < end_time * (1. - 1e-12) && step < last_step)
      {
        const double free_step = free_time_step();
        dt                     = landing_time_step(free_step);
        unsigned int          cuts_this_step = 0;
        const FlowSolveReport report         = solve_step(cuts_this_step);
        accept_step(report, cuts_this_step == 0 && dt < free_step);

        const bool write_this_step =
          parameters.output.vtu_interval > 0 &&
          (step % parameters.output.vtu_interval == 0 || time >= end_time * (1. - 1e-12));
        if (write_this_step)
          write_vtu();

        const unsigned int inserted_before = inserted, removed_before = removed;
        const bool         remeshed        = update_mesh();
        check_area_change();
        write_time_series_row(report,
                              cuts_this_step,
                              inserted - inserted_before,
                              removed - removed_before,
                              remeshed);

        if (parameters.output.print_interval > 0 &&
            step % parameters.output.print_interval == 0)
          print_progress(report);
        if (checkpoint_every > 0 && step % checkpoint_every == 0)
          save_checkpoint();
      }
    if (checkpoint_every > 0)
      save_checkpoint();
    return write_final_summary();
  }


  // The particles of a new run come from the scene, those of a continued
  // run from its checkpoint. Either way the first mesh is made before the
  // loop, and the initial area is that of a new run's first mesh.
  void
  PFEMProblem::start_run()
  {
    refuse_unknown_checks(parameters, block_fills_tank(parameters.scene, h));
    if (options.restart)
      load_checkpoint();
    else
      create_tank_scene(parameters, particles);
    open_output_files();
    if (position_at_remesh.empty())
      position_at_remesh = particles.position;
    remesh(position_at_remesh);
    if (!options.restart)
      initial_area = area_without_door();
    start_simulated_time = time;
    std::cout << "pfem: " << particles.n_material() << " material and "
              << particles.size() - particles.n_material() << " wall particles, "
              << mesh.triangulation.n_active_cells() << " cells, area " << mesh.area
              << " m^2";
    if (!options.restart && initial_area != mesh.area)
      std::cout << " (" << initial_area << " m^2 without the cells at the door)";
    if (options.restart)
      std::cout << ", continued from step " << step << " at t = " << time << " s";
    std::cout << std::endl;
  }


  // The stable step, no more than the growth factor times the last accepted
  // step (after a cut, the step grows back gradually). A stable step below
  // the minimum (a particle, or the door, far too fast for the spacing)
  // stops the run.
  double
  PFEMProblem::free_time_step() const
  {
    const double stable = stable_time_step();
    if (stable < parameters.time.min_time_step)
      {
        std::ostringstream message;
        message << "step " << step + 1 << " at t = " << time << " s: the stable time step "
                << "C h / |v|max = " << stable << " s (|v|max = " << max_particle_speed()
                << " m/s) is below Time stepping/Minimum time step = "
                << parameters.time.min_time_step << " s; stopping";
        throw NumericalFailure(message.str());
      }
    if (last_time_step > 0.)
      return std::min(stable, parameters.time.growth_factor * last_time_step);
    return stable;
  }


  // The free step, shortened so that a step ends on the end time, and (with
  // a remesh interval) on the next remesh time. Within two free steps of a
  // remesh time, the rest is split into two equal steps rather than a free
  // and a tiny one; a multiple of the free step keeps it. The factors
  // 1 +- 1e-12 keep round-off in the remaining time from adding a step.
  double
  PFEMProblem::landing_time_step(const double free_step) const
  {
    double next = free_step;
    if (parameters.remeshing.remesh_interval > 0.)
      {
        const double remaining = time_to_next_interval();
        if (remaining <= 2. * free_step * (1. + 1e-12))
          next = remaining / std::ceil(remaining / free_step * (1. - 1e-12));
      }
    return std::min(next, parameters.time.end_time - time);
  }


  // Solves the step of length dt, halving dt until the nonlinear solve
  // converges and no element would invert. Before a cut, a mesh that only
  // moved with the particles is rebuilt at their present positions (no
  // insertion or removal): the moved mesh may be the cause.
  FlowSolveReport
  PFEMProblem::solve_step(unsigned int &cuts)
  {
    while (true)
      {
        const FlowSolveReport report  = solve_flow(dt);
        std::string           failure = report.failure;
        if (report.converged && would_invert(dt))
          failure = "an element would invert";
        if (failure.empty())
          return report;
        if (mesh_has_moved())
          {
            remesh(particles.position);
            ++remeshes;
            continue;
          }

        std::ostringstream message;
        message << "step " << step + 1 << " at t = " << time << " s, dt = " << dt
                << " s: " << failure;
        end_progress_line();
        if (parameters.time.on_failure == FailurePolicy::stop ||
            dt / 2. < parameters.time.min_time_step)
          throw NumericalFailure(message.str() + "; stopping");
        std::cout << message.str() << "; cutting the step" << std::endl;
        dt /= 2.;
        ++step_cuts;
        ++cuts;
      }
  }


  // The solved step is accepted: the particles move with its velocity (and
  // a law with dilatancy accumulates their strain first).
  void
  PFEMProblem::accept_step(const FlowSolveReport &report, const bool shortened_to_land)
  {
    total_picard += report.nonlinear_iterations;
    steps_at_iteration_limit += report.at_iteration_limit;
    steps_on_chord += report.ended_on_chord;
    // A step shortened to land on the end or a remesh time is no cut: the
    // next one may grow from the step before it.
    if (!shortened_to_land)
      last_time_step = dt;
    if (rheology->uses_accumulated_strain())
      accumulate_strain(dt);
    remember_edge_velocities();
    move_particles(dt);
    time += dt;
    ++step;
    has_flowed = has_flowed || max_particle_speed() >= parameters.time.rest_speed;
  }


  // The mesh of the next step: repair the particle distribution and remesh
  // when one is due, else move the mesh with the particles. Returns whether
  // it remeshed.
  bool
  PFEMProblem::update_mesh()
  {
    if (remesh_due())
      {
        keep_anderson_pairs();
        update_particle_distribution();
        remesh(particles.position);
        ++remeshes;
        return true;
      }
    TimerOutput::Scope t(timer, "2 triangulation rebuild");
    move_mesh(particles, mesh);
    return false;
  }


  void
  PFEMProblem::write_time_series_row(const FlowSolveReport &report,
                                     const unsigned int     cuts_this_step,
                                     const unsigned int     inserted_this_step,
                                     const unsigned int     removed_this_step,
                                     const bool             remeshed)
  {
    const Deposit deposit = measure_deposit();
    time_series.write_row({double(step),
                           time,
                           dt,
                           double(particles.size()),
                           double(mesh.triangulation.n_active_cells()),
                           area_moved,
                           mesh.area,
                           max_particle_speed(),
                           kinetic_energy(),
                           double(report.nonlinear_iterations),
                           double(cuts_this_step),
                           double(inserted_this_step),
                           double(removed_this_step),
                           double(n_isolated_material()),
                           deposit.runout,
                           deposit.height_at_wall,
                           double(remeshed),
                           double(report.linear_iterations)});
  }
} // namespace PFEM


// @sect3{The main function}
//
// The command line names the scene, optional further parameter files and
// overrides. Bad input and numerical failure end the run with one line on
// stderr and a non-zero exit code; nothing else is caught here.
namespace
{
  const char *const usage =
    "usage: step-pfem scene.prm [preset.prm]... [--set \"Section/Entry=value\"]... "
    "[--overwrite] [--restart] [--quiet]";

  void
  print_help()
  {
    std::cout << usage << "\n       step-pfem --print-parameters | --describe-parameters"
              << "\n\nRuns the PFEM scene described by the parameter file "
              << "(see prm/ for examples and doc/intro.md for the method).\n"
              << "--print-parameters writes a parameter file with every entry, its "
              << "default and documentation; --describe-parameters gives the allowed "
              << "values (both in doc/parameters.md).\n"
              << "Further parameter files (such as prm/presets/fast.prm) override "
              << "the entries they set, in order.\n"
              << "--set overrides one entry (repeatable); --overwrite replaces the "
              << "results of an earlier run in the output directory; --restart "
              << "continues the run from the checkpoint there; --quiet prints no "
              << "progress (progress lines go to stderr).\n"
              << "Exit codes: 0 success, 1 bad input, 2 bad command line, "
              << "3 numerical failure, 4 a check of Checks/Bounds failed." << std::endl;
  }


  void
  print_parameters(const bool as_parameter_file)
  {
    dealii::ParameterHandler prm;
    PFEM::Parameters::declare(prm);
    prm.print_parameters(std::cout,
                         as_parameter_file ? dealii::ParameterHandler::PRM :
                                             dealii::ParameterHandler::Description);
  }


  // The parameter files (the scene first), the --set overrides and the
  // options of a run; false if the command line is malformed.
  bool
  parse_command_line(const int                 argc,
                     char                    **argv,
                     std::vector<std::string> &files,
                     std::vector<std::string> &overrides,
                     PFEM::RunOptions         &options)
  {
    if (argc < 2 || argv[1][0] == '-')
      return false;
    files.emplace_back(argv[1]);
    for (int i = 2; i < argc; ++i)
      {
        const std::string argument = argv[i];
        if (!argument.empty() && argument[0] != '-')
          files.push_back(argument);
        else if (argument == "--set" && i + 1 < argc)
          overrides.emplace_back(argv[++i]);
        else if (argument == "--overwrite")
          overrides.emplace_back("Output/Overwrite=true");
        else if (argument == "--restart")
          options.restart = true;
        else if (argument == "--quiet")
          options.quiet = true;
        else
          return false;
      }
    return true;
  }
} // namespace


int
main(int argc, char **argv)
{
  dealii::Utilities::MPI::MPI_InitFinalize mpi(argc, argv, 1);
  const std::string first = argc >= 2 ? argv[1] : "";
  if (argc == 2 && (first == "--help" || first == "-h"))
    {
      print_help();
      return 0;
    }
  if (argc == 2 && (first == "--print-parameters" || first == "--describe-parameters"))
    {
      print_parameters(first == "--print-parameters");
      return 0;
    }

  std::vector<std::string> files, overrides;
  PFEM::RunOptions         options;
  if (!parse_command_line(argc, argv, files, overrides, options))
    {
      std::cerr << usage << std::endl;
      return 2;
    }
  try
    {
      const PFEM::Parameters parameters = PFEM::read_parameters(files, overrides);
      PFEM::PFEMProblem      problem(parameters, options);
      if (!problem.run())
        {
          std::cerr << "step-pfem: a check of Checks/Bounds failed" << std::endl;
          return 4;
        }
    }
  catch (const PFEM::InputError &e)
    {
      std::cerr << "step-pfem: error: " << e.what() << std::endl;
      return 1;
    }
  catch (const PFEM::NumericalFailure &e)
    {
      std::cerr << "step-pfem: numerical failure: " << e.what() << std::endl;
      return 3;
    }
  return 0;
}
