#include <pfem/particles.h>

#include <algorithm>

namespace PFEM
{
  template <int dim>
  unsigned int
  ParticleCloud<dim>::n_material() const
  {
    return std::count(kind.begin(), kind.end(), ParticleKind::material);
  }


  template <int dim>
  unsigned int
  ParticleCloud<dim>::add(const Point<dim>     &x,
                          const ParticleKind    k,
                          const Tensor<1, dim> &v,
                          const double          p,
                          const double          strain)
  {
    position.push_back(x);
    initial_position.push_back(x);
    velocity.push_back(v);
    pressure.push_back(p);
    accumulated_strain.push_back(strain);
    kind.push_back(k);
    id.push_back(next_id++);
    return position.size() - 1;
  }


  namespace
  {
    template <typename T>
    void
    erase_flagged(std::vector<T> &values, const std::vector<bool> &flag)
    {
      unsigned int kept = 0;
      for (unsigned int i = 0; i < values.size(); ++i)
        if (!flag[i])
          values[kept++] = values[i];
      values.resize(kept);
    }
  } // namespace


  template <int dim>
  void
  ParticleCloud<dim>::remove(const std::vector<bool> &remove_flag)
  {
    erase_flagged(position, remove_flag);
    erase_flagged(initial_position, remove_flag);
    erase_flagged(velocity, remove_flag);
    erase_flagged(pressure, remove_flag);
    erase_flagged(accumulated_strain, remove_flag);
    erase_flagged(kind, remove_flag);
    erase_flagged(id, remove_flag);
  }

  template class ParticleCloud<2>;
  template class ParticleCloud<3>;
} // namespace PFEM
