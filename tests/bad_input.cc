// Bad input gives one clear line that names the parameter (and the file) and
// what is allowed: a missing file, a syntax error, an unknown entry, a value
// outside its pattern, non-positive alpha and h, a spacing that would create
// more particles than allowed (or a scene too large for any spacing),
// inconsistent entries.

#include <pfem/parameters.h>

#include "tests.h"

#include <fstream>

using namespace PFEM;

namespace
{
  void
  check_rejected(const std::string &name, const std::string &content)
  {
    const std::string filename = name + ".prm";
    if (!content.empty())
      std::ofstream(filename) << content;
    try
      {
        read_parameters(filename);
        deallog << name << ": accepted (WRONG)" << std::endl;
      }
    catch (const InputError &e)
      {
        const std::string message = e.what();
        deallog << name << ": " << message << std::endl;
        deallog << "  one line: " << PFEMTests::check(message.find('\n') == std::string::npos)
                << std::endl;
      }
  }
} // namespace

int
main(int argc, char **argv)
{
  Utilities::MPI::MPI_InitFinalize mpi(argc, argv, 1);
  PFEMTests::LogToOutput           log;

  check_rejected("missing_file", "");
  check_rejected("syntax_error", "subsection Remeshing\n  Alpha 1.2\nend\n");
  check_rejected("unknown_entry", "subsection Remeshing\n  set Alpah = 1.2\nend\n");
  check_rejected("unknown_section", "subsection Remeshng\n  set Alpha = 1.2\nend\n");
  check_rejected("not_a_number", "subsection Remeshing\n  set Alpha = abc\nend\n");
  check_rejected("negative_alpha", "subsection Remeshing\n  set Alpha = -1\nend\n");
  check_rejected("zero_alpha", "subsection Remeshing\n  set Alpha = 0\nend\n");
  check_rejected("zero_spacing", "subsection Remeshing\n  set Particle spacing = 0\nend\n");
  check_rejected("negative_spacing", "subsection Remeshing\n  set Particle spacing = -0.001\nend\n");
  check_rejected("spacing_larger_than_column",
                 "subsection Scene\n  set Block width = 0.1\nend\n"
                 "subsection Remeshing\n  set Particle spacing = 0.2\nend\n");
  check_rejected("spacing_too_fine", "subsection Remeshing\n  set Particle spacing = 1e-7\nend\n");
  check_rejected("tank_lower_than_spacing", "subsection Scene\n  set Tank height = 1e-4\nend\n");
  check_rejected("scene_too_large", "subsection Scene\n  set Tank width = 1e300\nend\n");
  check_rejected("more_particles_than_allowed",
                 "subsection Remeshing\n  set Maximum particles = 100\nend\n");
  check_rejected("insertion_beyond_alpha",
                 "subsection Remeshing\n  set Alpha = 1.2\n  set Insertion radius = 1.5\nend\n");
  check_rejected("free_surface_alpha_beyond_alpha",
                 "subsection Remeshing\n  set Alpha = 1.2\n  set Free-surface alpha = 1.5\nend\n");
  check_rejected("unknown_rheology", "subsection Material\n  set Rheology = honey\nend\n");
  check_rejected("zero_density", "subsection Material\n  set Density = 0\nend\n");
  check_rejected("block_wider_than_tank",
                 "subsection Scene\n  set Block width = 0.5\n  set Tank width = 0.2\nend\n");
  check_rejected("wall_layers_out_of_range", "subsection Scene\n  set Wall layers = 20\nend\n");
  check_rejected("min_step_above_max",
                 "subsection Time stepping\n  set Minimum time step = 1\n"
                 "  set Maximum time step = 1e-3\nend\n");

  check_rejected("negative_friction",
                 "subsection Material\n  set Rheology = flow formulation\n"
                 "  subsection Flow formulation\n    set Friction b1 = -0.5\n  end\nend\n");
  check_rejected("newton_with_taylor_hood",
                 "subsection Flow solver\n  set Discretisation = Taylor-Hood\n"
                 "  set Newton fraction = 0.5\nend\n");
  check_rejected("anderson_across_steps_with_picard",
                 "subsection Flow solver\n  set Nonlinear solver = Picard\n"
                 "  set Anderson across steps = true\nend\n");
  check_rejected("chord_stopping_test_with_klu",
                 "subsection Flow solver\n  set Direct solver package = Amesos_Klu\n"
                 "  set Chord stopping test = true\nend\n");
  check_rejected("volume_correction_below_time_step",
                 "subsection Remeshing\n  set Volume correction time = 1e-6\nend\n"
                 "subsection Time stepping\n  set Maximum time step = 1e-4\nend\n");
  check_rejected("volume_correction_below_rest_time_step",
                 "subsection Remeshing\n  set Volume correction time = 1e-3\nend\n"
                 "subsection Time stepping\n  set Maximum time step = 1e-4\n"
                 "  set Maximum time step at rest = 1e-2\nend\n");
  check_rejected("remesh_interval_below_time_step",
                 "subsection Remeshing\n  set Remesh interval = 1e-5\nend\n"
                 "subsection Time stepping\n  set Maximum time step = 1e-4\nend\n");
  check_rejected("rest_time_step_below_time_step",
                 "subsection Time stepping\n  set Maximum time step = 1e-4\n"
                 "  set Maximum time step at rest = 1e-5\nend\n");
  check_rejected("zero_rest_speed",
                 "subsection Time stepping\n  set Maximum time step at rest = 1e-3\n"
                 "  set Rest speed = 0\nend\n");
  check_rejected("whole_moving_fraction_at_rest",
                 "subsection Time stepping\n  set Moving fraction at rest = 1\nend\n");
  check_rejected("volume_correction_by_strain_rate_with_taylor_hood",
                 "subsection Remeshing\n  set Volume correction time = 0.01\nend\n"
                 "subsection Flow solver\n  set Discretisation = Taylor-Hood\nend\n");
  check_rejected("negative_cohesion",
                 "subsection Material\n  subsection Flow formulation\n"
                 "    set Cohesion b2 = -1\n  end\nend\n");
  check_rejected("zero_characteristic_rate",
                 "subsection Material\n  set Rheology = strain-rate dependent\n"
                 "  subsection Strain-rate dependent\n    set Characteristic strain rate = 0\n"
                 "  end\nend\n");
  check_rejected("zero_upper_friction",
                 "subsection Material\n  set Rheology = strain-rate dependent\n"
                 "  subsection Strain-rate dependent\n    set Upper friction = 0\n"
                 "  end\nend\n");
  check_rejected("zero_minimum_strain_rate",
                 "subsection Material\n  set Rheology = flow formulation\n"
                 "  subsection Viscosity regularisation\n    set Minimum strain rate = 0\n"
                 "  end\nend\n");

  // What a continued run may not change (--restart): an entry of Scene,
  // Material or Remeshing, compared as text or as numbers; the end time and
  // the other sections may change.
  const std::string before = "subsection Material\n  set Density = 1000\nend\n"
                             "subsection Remeshing\n  set Alpha = 1.2\nend\n"
                             "subsection Scene\n  set Normalised end time = 4\nend\n"
                             "subsection Output\n  set VTU interval = 10\nend\n";
  const auto changes = [&](const std::string &after) {
    const auto changed = changed_scene_entries(before, after);
    deallog << "restart changes: " << changed.size();
    for (const auto &entry : changed)
      deallog << "; " << entry;
    deallog << std::endl;
  };
  changes(before);
  changes("subsection Material\n  set Density = 1e3\nend\n"
          "subsection Scene\n  set Normalised end time = 5\nend\n"
          "subsection Output\n  set VTU interval = 20\nend\n");
  changes("subsection Material\n  set Density = 999\nend\n"
          "subsection Remeshing\n  set Alpha = 1.3\nend\n");

  // A valid file is accepted.
  std::ofstream("valid.prm") << "subsection Remeshing\n  set Alpha = 1.3\nend\n";
  deallog << "valid file: alpha = " << read_parameters("valid.prm").remeshing.alpha << std::endl;
}
