#ifndef pfem_scene_h
#define pfem_scene_h

#include <pfem/parameters.h>
#include <pfem/particles.h>

namespace PFEM
{
  /**
   * The "tank" scene: a block of material particles on a regular grid (of
   * spacing h, or triangular with one particle per h^2: Scene/Particle
   * arrangement) against the left wall of an open tank; bottom, left and
   * right walls are rows of fixed particles of spacing h. The material
   * domain (its triangles include those that reach the first wall row) is
   * [0, block width] x [0, block height].
   */
  void
  create_tank_scene(const Parameters &parameters, ParticleCloud<2> &particles);

  /// True if the block fills the tank from wall to wall (still water).
  bool
  block_fills_tank(const Parameters::Scene &scene, const double h);
} // namespace PFEM

#endif
