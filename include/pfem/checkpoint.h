#ifndef pfem_checkpoint_h
#define pfem_checkpoint_h

#include <pfem/particles.h>

#include <string>
#include <utility>
#include <vector>

namespace PFEM
{
  /**
   * What a run needs, besides its parameters, to continue exactly where it
   * was: the particles (the only state that survives a step), the clock and
   * the counters of the summary, and how far the output files had got.
   */
  struct RunState
  {
    double       time         = 0.;
    unsigned int step         = 0;
    unsigned int step_cuts    = 0;
    unsigned int total_picard = 0;
    unsigned int steps_at_iteration_limit = 0;
    unsigned int steps_on_chord = 0;
    unsigned int inserted     = 0;
    unsigned int removed      = 0;
    unsigned int remeshes     = 0;
    double       initial_area = 0.;
    double       last_time_step = 0.; ///< of the last accepted step
    bool         has_flowed     = false; ///< a particle reached the rest speed
    double       wall_time      = 0.; ///< [s] of the run so far, all its parts

    /// Length in bytes of time_series.csv at the checkpoint.
    unsigned long long time_series_bytes = 0;

    /// The ParaView records (time, file name) written so far.
    std::vector<std::pair<double, std::string>> vtu_records;

    /// Taylor-Hood with carried edge velocities: the ids of the two end
    /// particles of each edge of the last step (two per edge), and the
    /// velocity at its middle (dim per edge).
    std::vector<unsigned int> edge_particle_ids;
    std::vector<double>       edge_velocities;

    /// With Remeshing/Remesh displacement > 0: the particle positions at
    /// the last remesh (dim per particle), from which the continued run
    /// rebuilds the same mesh; empty if the mesh is that of the particles.
    std::vector<double> position_at_remesh;

    /// With Remeshing/Free-surface alpha: the ids of the particles that were
    /// not exposed in the mesh before the last remesh (sorted), which that
    /// remesh used and the continued run uses again.
    std::vector<unsigned int> interior_ids_at_remesh;
  };

  /// Write the state and the particles to `filename` (binary, exact; via a
  /// temporary file, so a checkpoint is never half-written).
  template <int dim>
  void
  save_checkpoint(const std::string        &filename,
                  const RunState           &state,
                  const ParticleCloud<dim> &particles);

  /// Read what save_checkpoint() wrote. Throws InputError if the file is
  /// missing or is not a checkpoint of this version and dimension.
  template <int dim>
  void
  load_checkpoint(const std::string  &filename,
                  RunState           &state,
                  ParticleCloud<dim> &particles);
} // namespace PFEM

#endif
