#include <pfem/scene.h>

#include <cmath>

namespace PFEM
{
  namespace
  {
    unsigned int
    n_spacings(const double length, const double h)
    {
      return static_cast<unsigned int>(std::lround(length / h));
    }
  } // namespace


  bool
  block_fills_tank(const Parameters::Scene &scene, const double h)
  {
    return n_spacings(scene.block_width, h) >= n_spacings(scene.tank_width, h);
  }


  void
  create_tank_scene(const Parameters &parameters, ParticleCloud<2> &particles)
  {
    const auto        &scene  = parameters.scene;
    const double       h      = parameters.remeshing.particle_spacing;
    const unsigned int n_tank = n_spacings(scene.tank_width, h);
    const unsigned int n_wall = n_spacings(scene.tank_height, h);
    const unsigned int layers = scene.wall_layers;

    // Material: columns x = h ... block width (stopping one spacing short
    // of the right wall), rows y = h ... block height. A door, if any,
    // stands one spacing beyond the last column, so that the material is
    // the same with and without it.
    const bool         door = scene.door_speed > 0.;
    const unsigned int n_block = n_spacings(scene.block_width, h);
    const unsigned int nx = std::min(n_block, n_tank - 1);
    const unsigned int ny = n_spacings(scene.block_height, h);
    for (unsigned int j = 1; j <= ny; ++j)
      for (unsigned int i = 1; i <= nx; ++i)
        particles.add(Point<2>(i * h, j * h), ParticleKind::material);

    // The door: one column of wall particles that moves up at the door speed
    // (a moving no-slip wall).
    if (door)
      for (unsigned int j = 1; j <= ny; ++j)
        particles.add(Point<2>((nx + 1) * h, j * h),
                      ParticleKind::wall,
                      Tensor<1, 2>({0., scene.door_speed}));

    // Bottom rows, spanning the side walls' layers too.
    for (unsigned int l = 0; l < layers; ++l)
      for (int i = -static_cast<int>(l); i <= static_cast<int>(n_tank + l); ++i)
        particles.add(Point<2>(i * h, -1. * l * h), ParticleKind::wall);

    // Left and right walls.
    for (unsigned int l = 0; l < layers; ++l)
      for (unsigned int j = 1; j <= n_wall; ++j)
        {
          particles.add(Point<2>(-1. * l * h, j * h), ParticleKind::wall);
          particles.add(Point<2>((n_tank + l) * h, j * h), ParticleKind::wall);
        }
  }
} // namespace PFEM
