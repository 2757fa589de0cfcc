#ifndef pfem_mesh_h
#define pfem_mesh_h

#include <deal.II/grid/tria.h>

#include <pfem/parameters.h>
#include <pfem/particles.h>
#include <pfem/remesher.h>

#include <vector>

namespace PFEM
{
  /// Boundary ids of the rebuilt mesh.
  namespace BoundaryId
  {
    constexpr types::boundary_id free_surface = 1;
    constexpr types::boundary_id wall         = 2;
  } // namespace BoundaryId

  /**
   * The finite element mesh of one time step. Its vertices are the
   * particles that lie in at least one kept triangle; `particle_of_vertex`
   * maps a triangulation vertex to its particle and `vertex_of_particle` back
   * (numbers::invalid_unsigned_int for isolated particles).
   */
  struct ParticleMesh
  {
    Triangulation<2>          triangulation;
    std::vector<unsigned int> particle_of_vertex;
    std::vector<unsigned int> vertex_of_particle;

    /// Total area of the cells.
    double area = 0.;

    /// What the mesh was built from: the alpha shape's triangles (particle
    /// indices) and the ids and kinds of the particles at that time.
    std::vector<std::array<unsigned int, 3>> triangles;
    std::vector<unsigned int>                particle_ids;
    std::vector<ParticleKind>                particle_kinds;
  };

  /**
   * Rebuild `mesh` from the kept triangles of the alpha shape: vertices in
   * particle order, cells with positive orientation in the given order (a
   * function of the triangles alone, not of the positions), boundary faces
   * marked wall (both ends wall particles) or free surface.
   */
  void
  build_mesh(const ParticleCloud<2> &particles,
             const AlphaShape       &alpha_shape,
             ParticleMesh           &mesh,
             CellOrder               cell_order = CellOrder::alpha_shape);

  /**
   * True if build_mesh(particles, alpha_shape, mesh) would give `mesh` again,
   * up to the positions of its vertices: the same triangles in the same
   * order, on the same particles. Then move_mesh() gives the very mesh that
   * a rebuild would.
   */
  bool
  has_same_cells(const ParticleMesh     &mesh,
                 const ParticleCloud<2> &particles,
                 const AlphaShape       &alpha_shape);

  /**
   * Move the vertices of `mesh` to the present positions of their particles,
   * keeping its cells (a Lagrangian step between remeshes), and update its
   * area.
   */
  void
  move_mesh(const ParticleCloud<2> &particles, ParticleMesh &mesh);

  /// Sum of the areas of the given triangles at the given positions.
  double
  total_area(const std::vector<std::array<unsigned int, 3>> &triangles,
             const std::vector<Point<2>>                     &positions);
} // namespace PFEM

#endif
