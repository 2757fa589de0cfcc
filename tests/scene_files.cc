// Every scene committed under prm/ is a valid, consistent parameter file. For
// the column collapses, the column, material and end time are printed, so that
// a scene that no longer matches the shared experiment data shows as a diff.
// Each preset of prm/presets/, read after a scene, sets its spacing, time
// step and tolerance and leaves the scene's column alone.

#include <pfem/parameters.h>
#include <pfem/particles.h>
#include <pfem/scene.h>

#include "tests.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

using namespace PFEM;

int
main(int argc, char **argv)
{
  Utilities::MPI::MPI_InitFinalize mpi(argc, argv, 1);
  PFEMTests::LogToOutput           log(6);

  std::vector<std::filesystem::path> files;
  for (const auto &entry : std::filesystem::recursive_directory_iterator(PFEM_SOURCE_DIR "/prm"))
    if (entry.path().extension() == ".prm" &&
        entry.path().parent_path().filename() != "presets")
      files.push_back(entry.path());
  std::sort(files.begin(), files.end());

  for (const auto &file : files)
    {
      const std::string name = std::filesystem::relative(file, PFEM_SOURCE_DIR).string();
      try
        {
          const Parameters p = read_parameters(file.string());
          deallog << name << ": l_i = " << p.scene.block_width
                  << " m, h_i = " << p.scene.block_height << " m, rho = " << p.material.density
                  << ", " << p.material.rheology << " b1 = " << p.material.friction_b1
                  << ", h = " << p.remeshing.particle_spacing
                  << " m, end time = " << p.time.end_time << " s" << std::endl;
        }
      catch (const InputError &e)
        {
          deallog << name << ": REJECTED: " << e.what() << std::endl;
        }
    }
  deallog << files.size() << " scene files" << std::endl;

  const std::string scene = PFEM_SOURCE_DIR "/prm/column_collapse/kcl_test03.prm";
  for (const std::string preset : {"fast", "balanced", "reference"})
    {
      const Parameters p = read_parameters(
        {scene, PFEM_SOURCE_DIR "/prm/presets/" + preset + ".prm"}, {});
      deallog << "kcl_test03 + " << preset << ": l_i = " << p.scene.block_width
              << " m, h = " << p.remeshing.particle_spacing
              << " m, dt_max = " << p.time.max_time_step
              << " s, tolerance = " << p.solver.nonlinear_tolerance << std::endl;
    }

  // The speed presets keep the scene's spacing, time step and tolerance and
  // change only how it is solved.
  for (const std::string preset : {"kept_mesh_float", "converged_minute", "two_iterations"})
    {
      const Parameters p = read_parameters(
        {scene, PFEM_SOURCE_DIR "/prm/presets/" + preset + ".prm"}, {});
      const auto &s = p.solver;
      deallog << "kcl_test03 + " << preset << ": h = " << p.remeshing.particle_spacing
              << " m, dt_max = " << p.time.max_time_step << " s, tolerance = "
              << s.nonlinear_tolerance << ", single-precision factor = "
              << (s.direct_solver_package == DirectSolverPackage::supernodal_ldlt_single)
              << ", backward error = " << s.direct_backward_error
              << ", remesh displacement = " << p.remeshing.remesh_displacement
              << ", error estimate = " << s.nonlinear_error_estimate
              << ", iterations = " << s.max_nonlinear_iterations
              << (s.accept_at_iteration_limit ? " (accepted)" : "")
              << ", moving fraction at rest = " << p.time.rest_moving_fraction
              << ", Anderson across steps = " << s.anderson_across_steps
              << ", chord test = " << s.chord_stopping_test
              << ", velocity scale = " << s.nonlinear_velocity_scale
              << " m/s, dt at rest = " << p.time.rest_time_step << " s, cells in particle order = "
              << (p.remeshing.cell_order == CellOrder::particles) << std::endl;
    }

  // A lifted door stands one spacing beyond the column: the material is the
  // same as when the door is removed at t = 0.
  for (const std::string door_speed : {"0", "1.5"})
    {
      const Parameters p = read_parameters({scene}, {"Scene/Door speed=" + door_speed});
      ParticleCloud<2> particles;
      create_tank_scene(p, particles);
      double material_right = 0., door_x = -1.;
      for (unsigned int i = 0; i < particles.size(); ++i)
        if (particles.kind[i] == ParticleKind::material)
          material_right = std::max(material_right, particles.position[i][0]);
        else if (particles.is_moving_wall(i))
          door_x = particles.position[i][0];
      deallog << "kcl_test03, door speed " << door_speed << ": " << particles.n_material()
              << " material particles up to x = " << material_right << " m";
      if (door_x > 0.)
        deallog << ", door at x = " << door_x << " m";
      deallog << std::endl;
    }
}
