#include <pfem/scene.h>

#include <algorithm>
#include <cmath>
#include <vector>

namespace PFEM
{
  namespace
  {
    unsigned int
    n_spacings(const double length, const double h)
    {
      return static_cast<unsigned int>(std::lround(length / h));
    }

    /// Side of the equilateral triangles that hold one particle per h^2.
    double
    hexagonal_side(const double h)
    {
      return h * std::sqrt(2. / std::sqrt(3.));
    }

    /// The rows of a block of material particles, and where a door by its
    /// side stands: one spacing beyond it, so that the material is the same
    /// with and without the door.
    struct MaterialBlock
    {
      std::vector<double> row_heights;
      double              door_x;
    };

    /// Material on the square grid: columns x = h ... nx h (the block's
    /// side, or one spacing short of the right wall), rows y = h ... ny h.
    MaterialBlock
    add_square_block(const unsigned int nx,
                     const unsigned int ny,
                     const double       h,
                     ParticleCloud<2>  &particles)
    {
      MaterialBlock block{{}, (nx + 1) * h};
      for (unsigned int j = 1; j <= ny; ++j)
        {
          block.row_heights.push_back(j * h);
          for (unsigned int i = 1; i <= nx; ++i)
            particles.add(Point<2>(i * h, j * h), ParticleKind::material);
        }
      return block;
    }

    /// Material on the triangular grid of side s = hexagonal_side(h),
    /// stretched a little to fit the block: rows of nx particles at x = i w,
    /// w = block width / nx (the last at the block's side), and between them
    /// rows shifted by w/2 towards the left wall that end with one more
    /// particle at the side, so that the block has straight sides. ny rows,
    /// block height / ny apart, the top one at the block height. nx and ny
    /// are the nearest whole numbers of sides and of row heights
    /// s sqrt(3)/2.
    MaterialBlock
    add_hexagonal_block(const Parameters::Scene &scene, const double h, ParticleCloud<2> &particles)
    {
      const double       side   = hexagonal_side(h);
      // At least 1 each: the block is at least h wide and high
      // (check_scene()), and h / 1.075 h and h / 0.93 h round to 1.
      const unsigned int nx     = n_spacings(scene.block_width, side);
      const unsigned int ny     = n_spacings(scene.block_height, side * std::sqrt(3.) / 2.);
      const double       width  = scene.block_width / nx;
      const double       height = scene.block_height / ny;
      MaterialBlock      block{{}, scene.block_width + width};
      for (unsigned int j = 1; j <= ny; ++j)
        {
          const double y = j * height;
          block.row_heights.push_back(y);
          const bool shifted = j % 2 == 1;
          for (unsigned int i = 1; i <= nx; ++i)
            particles.add(Point<2>((shifted ? i - 0.5 : i) * width, y), ParticleKind::material);
          if (shifted)
            particles.add(Point<2>(scene.block_width, y), ParticleKind::material);
        }
      return block;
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

    const MaterialBlock block =
      scene.hexagonal_arrangement ?
        add_hexagonal_block(scene, h, particles) :
        add_square_block(std::min(n_spacings(scene.block_width, h), n_tank - 1),
                         n_spacings(scene.block_height, h),
                         h,
                         particles);

    // The door: one column of wall particles, one per row of material, that
    // moves up at the door speed (a moving no-slip wall).
    if (scene.door_speed > 0.)
      for (const double y : block.row_heights)
        particles.add(Point<2>(block.door_x, y),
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
