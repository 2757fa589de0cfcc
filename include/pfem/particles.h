#ifndef pfem_particles_h
#define pfem_particles_h

#include <deal.II/base/point.h>
#include <deal.II/base/tensor.h>

#include <vector>

namespace PFEM
{
  using namespace dealii;

  enum class ParticleKind : unsigned char
  {
    material, ///< carries the continuum; moves with the flow
    wall      ///< fixed: a no-slip Dirichlet node of every mesh it is in
  };

  /**
   * The particle cloud: every particle carries all the state of the method.
   * Stored as a structure of arrays; index i refers to the same particle in
   * every array until the next call of remove() or add().
   */
  template <int dim>
  class ParticleCloud
  {
  public:
    std::vector<Point<dim>>     position;
    std::vector<Tensor<1, dim>> velocity;
    std::vector<double>         pressure;
    std::vector<double>         accumulated_strain; ///< deviatoric shear strain
    std::vector<Point<dim>>     initial_position; ///< where it started (or was inserted)
    std::vector<ParticleKind>   kind;
    std::vector<unsigned int>   id; ///< stable over the whole run

    unsigned int
    size() const
    {
      return position.size();
    }

    bool
    is_wall(const unsigned int i) const
    {
      return kind[i] == ParticleKind::wall;
    }

    /// A wall particle with a velocity: the lifted door is the only one.
    bool
    is_moving_wall(const unsigned int i) const
    {
      return is_wall(i) && velocity[i].norm_square() > 0.;
    }

    unsigned int
    n_material() const;

    /// Append a particle and give it a new id; returns its index.
    unsigned int
    add(const Point<dim>     &x,
        const ParticleKind    k,
        const Tensor<1, dim> &v        = Tensor<1, dim>(),
        const double          p        = 0.,
        const double          strain   = 0.);

    /// Remove the particles flagged in `remove_flag` (keeps the order).
    void
    remove(const std::vector<bool> &remove_flag);

    /// The id the next added particle will get (stored in checkpoints).
    unsigned int next_id = 0;
  };
} // namespace PFEM

#endif
