#ifndef pfem_remesher_h
#define pfem_remesher_h

#include <deal.II/base/point.h>

#include <array>
#include <vector>

namespace PFEM
{
  using namespace dealii;

  /// What a boundary edge of the alpha shape touches.
  enum class BoundaryKind : unsigned char
  {
    free_surface, ///< at least one end is a material particle
    wall          ///< both ends are wall particles: wall contact
  };

  /**
   * The result of one remeshing: the triangles of the Delaunay triangulation
   * that the alpha shape keeps, with their boundary and connectivity.
   * Indices refer to the particle array that was passed in.
   */
  struct AlphaShape
  {
    /// Kept triangles, counter-clockwise (positive area).
    std::vector<std::array<unsigned int, 3>> triangles;

    /// Edges of kept triangles that have no kept neighbour.
    struct BoundaryEdge
    {
      unsigned int first, second;
      BoundaryKind kind;
    };
    std::vector<BoundaryEdge> boundary_edges;

    /// Per particle: is it a vertex of at least one kept triangle?
    std::vector<bool> in_mesh;

    /// Per kept triangle: the index of the body (edge-connected component).
    std::vector<unsigned int> body;
    unsigned int              n_bodies = 0;

    /// Number of particles in no kept triangle.
    unsigned int
    n_isolated() const;
  };

  /**
   * Delaunay triangulation of all particles followed by the alpha shape:
   * a triangle is kept when its circumradius is at most `alpha * h` and at
   * least one of its vertices is not a wall particle. With
   * `drop_dry_wall_triangles`, a triangle with two wall vertices is also
   * discarded if one of its material-wall edges is on the boundary: it spans
   * the dry wall above or ahead of a contact line.
   *
   * `exposed` (empty, or one flag per particle) marks the material
   * particles that were on the free surface of the last mesh, and the
   * particles in no triangle of it. A triangle whose three vertices are all
   * exposed is new contact across a free surface (a closing gap, a drop
   * landing, a jet reaching a dry wall): it is kept only if its
   * circumradius is at most `exposed_alpha * h`.
   *
   * Boundary edges run with the kept body on their left.
   *
   * This is the only part of the program that uses CGAL.
   */
  AlphaShape
  compute_alpha_shape(const std::vector<Point<2>> &positions,
                      const std::vector<bool>     &is_wall,
                      const double                 alpha,
                      const double                 h,
                      const bool                   drop_dry_wall_triangles = false,
                      const std::vector<bool>     &exposed = {},
                      const double                 exposed_alpha = 0.);

  /// Circumradius of the triangle (a, b, c).
  double
  circumradius(const Point<2> &a, const Point<2> &b, const Point<2> &c);

  /// Signed area of the triangle (a, b, c): positive if counter-clockwise.
  double
  signed_area(const Point<2> &a, const Point<2> &b, const Point<2> &c);
} // namespace PFEM

#endif
