#include <deal.II/grid/grid_tools.h>

#include <pfem/mesh.h>

#include <algorithm>
#include <numeric>

namespace PFEM
{
  namespace
  {
    double
    sum_of_cell_areas(const Triangulation<2> &triangulation)
    {
      double area = 0.;
      for (const auto &cell : triangulation.active_cell_iterators())
        area += cell->measure();
      return area;
    }


    /// The alpha shape's triangles in the given order (as indices).
    std::vector<unsigned int>
    cell_sequence(const std::vector<std::array<unsigned int, 3>> &triangles,
                  const CellOrder                                 cell_order)
    {
      std::vector<unsigned int> sequence(triangles.size());
      std::iota(sequence.begin(), sequence.end(), 0u);
      if (cell_order == CellOrder::particles)
        {
          // Each triangle's particle indices, ascending, compared lexicographically.
          std::vector<std::array<unsigned int, 3>> sorted = triangles;
          for (auto &t : sorted)
            std::sort(t.begin(), t.end());
          // Distinct triangles: distinct keys, so one order.
          std::sort(sequence.begin(),
                    sequence.end(),
                    [&sorted](const unsigned int a, const unsigned int b) {
                      return sorted[a] < sorted[b];
                    });
        }
      return sequence;
    }
  } // namespace


  void
  build_mesh(const ParticleCloud<2> &particles,
             const AlphaShape       &alpha_shape,
             ParticleMesh           &mesh,
             const CellOrder         cell_order)
  {
    // Number the vertices: the particles in the mesh, in particle order.
    mesh.vertex_of_particle.assign(particles.size(), numbers::invalid_unsigned_int);
    mesh.particle_of_vertex.clear();
    std::vector<Point<2>> vertices;
    for (unsigned int i = 0; i < particles.size(); ++i)
      if (alpha_shape.in_mesh[i])
        {
          mesh.vertex_of_particle[i] = vertices.size();
          mesh.particle_of_vertex.push_back(i);
          vertices.push_back(particles.position[i]);
        }

    // The alpha shape delivers counter-clockwise triangles, which is the
    // positive orientation of deal.II's reference triangle.
    const std::vector<unsigned int> sequence = cell_sequence(alpha_shape.triangles, cell_order);
    std::vector<CellData<2>>        cells(sequence.size(), CellData<2>(3));
    for (unsigned int c = 0; c < cells.size(); ++c)
      for (unsigned int v = 0; v < 3; ++v)
        cells[c].vertices[v] = mesh.vertex_of_particle[alpha_shape.triangles[sequence[c]][v]];

    mesh.triangulation.clear();
    mesh.triangulation.create_triangulation(vertices, cells, SubCellData());

    for (const auto &cell : mesh.triangulation.active_cell_iterators())
      {
        for (const auto f : cell->face_indices())
          if (cell->face(f)->at_boundary())
            {
              const bool both_wall =
                particles.is_wall(mesh.particle_of_vertex[cell->face(f)->vertex_index(0)]) &&
                particles.is_wall(mesh.particle_of_vertex[cell->face(f)->vertex_index(1)]);
              cell->face(f)->set_boundary_id(both_wall ? BoundaryId::wall :
                                                         BoundaryId::free_surface);
            }
      }
    mesh.area           = sum_of_cell_areas(mesh.triangulation);
    mesh.triangles      = alpha_shape.triangles;
    mesh.particle_ids   = particles.id;
    mesh.particle_kinds = particles.kind;
  }


  bool
  has_same_cells(const ParticleMesh     &mesh,
                 const ParticleCloud<2> &particles,
                 const AlphaShape       &alpha_shape)
  {
    return mesh.triangulation.n_active_cells() > 0 && mesh.triangles == alpha_shape.triangles &&
           mesh.particle_ids == particles.id && mesh.particle_kinds == particles.kind;
  }


  void
  move_mesh(const ParticleCloud<2> &particles, ParticleMesh &mesh)
  {
    for (const auto &cell : mesh.triangulation.active_cell_iterators())
      for (const unsigned int v : cell->vertex_indices())
        cell->vertex(v) = particles.position[mesh.particle_of_vertex[cell->vertex_index(v)]];
    mesh.area = sum_of_cell_areas(mesh.triangulation);
  }


  double
  total_area(const std::vector<std::array<unsigned int, 3>> &triangles,
             const std::vector<Point<2>>                     &positions)
  {
    double area = 0.;
    for (const auto &t : triangles)
      area += signed_area(positions[t[0]], positions[t[1]], positions[t[2]]);
    return area;
  }
} // namespace PFEM
