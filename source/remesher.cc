// The remesher: Delaunay triangulation of the particle cloud and the alpha
// shape that decides which of its triangles are part of the fluid domain.
// This is the only translation unit of the program that includes CGAL.

#include <deal.II/base/exceptions.h>
#include <deal.II/base/numbers.h>

#include <CGAL/Delaunay_triangulation_2.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Triangulation_data_structure_2.h>
#include <CGAL/Triangulation_face_base_with_info_2.h>
#include <CGAL/Triangulation_vertex_base_with_info_2.h>

#include <pfem/remesher.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <utility>

namespace PFEM
{
  namespace
  {
    using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
    // Each vertex carries the index of its particle, each face the index of
    // its kept triangle (or not_kept).
    using VertexBase =
      CGAL::Triangulation_vertex_base_with_info_2<unsigned int, Kernel>;
    using FaceBase =
      CGAL::Triangulation_face_base_with_info_2<unsigned int, Kernel>;
    using DataStructure =
      CGAL::Triangulation_data_structure_2<VertexBase, FaceBase>;
    using Delaunay = CGAL::Delaunay_triangulation_2<Kernel, DataStructure>;

    constexpr unsigned int not_kept = numbers::invalid_unsigned_int;

    // Squared circumradius from R = |ab| |bc| |ca| / (4 |area|); infinite
    // for degenerate triangles. Comparing squares spares three roots.
    inline double
    circumradius_squared(const Point<2> &a,
                         const Point<2> &b,
                         const Point<2> &c,
                         const double    area)
    {
      if (area == 0.)
        return std::numeric_limits<double>::infinity();
      return a.distance_square(b) * b.distance_square(c) *
             c.distance_square(a) / (16. * area * area);
    }
  } // namespace



  unsigned int
  AlphaShape::n_isolated() const
  {
    return static_cast<unsigned int>(
      std::count(in_mesh.begin(), in_mesh.end(), false));
  }



  double
  signed_area(const Point<2> &a, const Point<2> &b, const Point<2> &c)
  {
    return 0.5 *
           ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]));
  }



  double
  circumradius(const Point<2> &a, const Point<2> &b, const Point<2> &c)
  {
    return std::sqrt(circumradius_squared(a, b, c, signed_area(a, b, c)));
  }



  namespace
  {
    using FaceHandle = Delaunay::Face_handle;

    // CGAL's predicates are meaningless for NaN or infinite coordinates:
    // refuse them here with a readable message instead. The range insertion
    // sorts the points along a Hilbert curve first. A point coinciding with
    // an existing vertex is merged into it and the vertex keeps the index of
    // one of them only: the others end up in no triangle, i.e. isolated.
    void
    insert_particles(const std::vector<Point<2>> &positions, Delaunay &triangulation)
    {
      std::vector<std::pair<Kernel::Point_2, unsigned int>> points;
      points.reserve(positions.size());
      for (unsigned int i = 0; i < positions.size(); ++i)
        {
          AssertThrow(std::isfinite(positions[i][0]) &&
                        std::isfinite(positions[i][1]),
                      ExcMessage("Particle " + std::to_string(i) +
                                 " has a non-finite position."));
          points.emplace_back(Kernel::Point_2(positions[i][0], positions[i][1]),
                              i);
        }
      triangulation.insert(points.begin(), points.end());
    }


    // Pass 1: a face is a candidate if it is small enough and touches
    // material; the others are marked not_kept, the candidates 0. The signed
    // area is computed from the particle positions, so that kept triangles
    // are counter-clockwise in the arithmetic the solver uses too (CGAL's
    // exact orientation test can disagree on needle-like faces, which have
    // an enormous circumradius anyway).
    std::vector<FaceHandle>
    small_material_faces(Delaunay                    &triangulation,
                         const std::vector<Point<2>> &positions,
                         const std::vector<bool>     &is_wall,
                         const double                 max_radius,
                         const std::vector<bool>     &exposed,
                         const double                 max_exposed_radius)
    {
      constexpr unsigned int candidate                  = 0;
      const double           max_radius_squared         = max_radius * max_radius;
      const double           max_exposed_radius_squared = max_exposed_radius * max_exposed_radius;
      std::vector<FaceHandle> candidates;
      candidates.reserve(2 * positions.size());
      for (const FaceHandle face : triangulation.finite_face_handles())
        {
          face->info()          = not_kept;
          const unsigned int v0 = face->vertex(0)->info();
          const unsigned int v1 = face->vertex(1)->info();
          const unsigned int v2 = face->vertex(2)->info();
          if (is_wall[v0] && is_wall[v1] && is_wall[v2])
            continue;

          const Point<2> &a    = positions[v0];
          const Point<2> &b    = positions[v1];
          const Point<2> &c    = positions[v2];
          const double    area = signed_area(a, b, c);
          const bool      all_exposed =
            !exposed.empty() && exposed[v0] && exposed[v1] && exposed[v2];
          if (!(area > 0.) ||
              !(circumradius_squared(a, b, c, area) <=
                (all_exposed ? max_exposed_radius_squared : max_radius_squared)))
            continue;
          face->info() = candidate;
          candidates.push_back(face);
        }
      return candidates;
    }


    // Pass 1b (optional): a candidate with two wall vertices whose
    // material-wall edge has no candidate on its other side spans a dry part
    // of the wall, above or ahead of the contact line. It is not material:
    // kept, it would hang on its no-slip wall nodes and pull the free
    // surface up the wall. Decided on the candidates of pass 1 only, so the
    // rule does not eat into the wetted wall layer.
    std::vector<bool>
    dry_wall_faces(const Delaunay                &triangulation,
                   const std::vector<FaceHandle> &candidates,
                   const std::vector<bool>       &is_wall)
    {
      std::vector<bool> dry(candidates.size(), false);
      for (unsigned int k = 0; k < candidates.size(); ++k)
        {
          const FaceHandle &face     = candidates[k];
          int               material = -1, n_wall = 0;
          for (int i = 0; i < 3; ++i)
            if (is_wall[face->vertex(i)->info()])
              ++n_wall;
            else
              material = i;
          if (n_wall != 2)
            continue;
          // The material-wall edges are the ones opposite the wall vertices.
          for (int i = 0; i < 3; ++i)
            if (i != material)
              {
                const FaceHandle other = face->neighbor(i);
                if (triangulation.is_infinite(other) || other->info() == not_kept)
                  dry[k] = true;
              }
        }
      return dry;
    }


    // The candidates that are not dry become the shape's triangles: each
    // face's info is then the index of its triangle. Returns the kept faces
    // in the order of the triangles.
    std::vector<FaceHandle>
    keep_faces(const std::vector<FaceHandle> &candidates,
               const std::vector<bool>       &dry,
               AlphaShape                    &shape)
    {
      std::vector<FaceHandle> kept_faces;
      kept_faces.reserve(candidates.size());
      shape.triangles.reserve(candidates.size());
      for (unsigned int k = 0; k < candidates.size(); ++k)
        {
          const FaceHandle &face = candidates[k];
          if (dry[k])
            {
              face->info() = not_kept;
              continue;
            }
          const unsigned int v0 = face->vertex(0)->info();
          const unsigned int v1 = face->vertex(1)->info();
          const unsigned int v2 = face->vertex(2)->info();
          face->info()          = shape.triangles.size();
          shape.triangles.push_back({{v0, v1, v2}});
          kept_faces.push_back(face);
          shape.in_mesh[v0] = shape.in_mesh[v1] = shape.in_mesh[v2] = true;
        }
      return kept_faces;
    }


    // Pass 2: boundary edges and bodies. The edge opposite vertex i of a CCW
    // face runs from vertex i+1 to vertex i+2, so boundary edges are oriented
    // with the body on their left. Bodies are found by a depth-first search
    // through edges shared by kept faces.
    void
    find_bodies_and_boundary(const Delaunay                &triangulation,
                             const std::vector<FaceHandle> &kept_faces,
                             const std::vector<bool>       &is_wall,
                             AlphaShape                    &shape)
    {
      const auto is_kept = [&](const FaceHandle &face) {
        return !triangulation.is_infinite(face) && face->info() != not_kept;
      };

      shape.body.assign(shape.triangles.size(), not_kept);
      std::vector<unsigned int> stack;
      for (unsigned int seed = 0; seed < kept_faces.size(); ++seed)
        {
          if (shape.body[seed] != not_kept)
            continue;
          const unsigned int body = shape.n_bodies++;
          shape.body[seed]        = body;
          stack.push_back(seed);
          while (!stack.empty())
            {
              const unsigned int t = stack.back();
              stack.pop_back();
              const FaceHandle face = kept_faces[t];
              for (int i = 0; i < 3; ++i)
                {
                  const FaceHandle neighbor = face->neighbor(i);
                  if (is_kept(neighbor))
                    {
                      const unsigned int n = neighbor->info();
                      if (shape.body[n] == not_kept)
                        {
                          shape.body[n] = body;
                          stack.push_back(n);
                        }
                    }
                  else
                    {
                      const unsigned int first  = shape.triangles[t][(i + 1) % 3];
                      const unsigned int second = shape.triangles[t][(i + 2) % 3];
                      shape.boundary_edges.push_back(
                        {first,
                         second,
                         (is_wall[first] && is_wall[second]) ?
                           BoundaryKind::wall :
                           BoundaryKind::free_surface});
                    }
                }
            }
        }
    }
  } // namespace



  AlphaShape
  compute_alpha_shape(const std::vector<Point<2>> &positions,
                      const std::vector<bool>     &is_wall,
                      const double                 alpha,
                      const double                 h,
                      const bool                   drop_dry_wall_triangles,
                      const std::vector<bool>     &exposed,
                      const double                 exposed_alpha)
  {
    const unsigned int n_particles = positions.size();
    AssertDimension(is_wall.size(), n_particles);
    Assert(exposed.empty() || exposed.size() == n_particles,
           ExcDimensionMismatch(exposed.size(), n_particles));
    AssertThrow(alpha > 0. && h > 0.,
                ExcMessage("The alpha shape needs alpha > 0 and h > 0."));

    AlphaShape shape;
    shape.in_mesh.assign(n_particles, false);

    Delaunay triangulation;
    insert_particles(positions, triangulation);
    if (triangulation.dimension() < 2)
      return shape; // fewer than three distinct or only collinear points

    const std::vector<FaceHandle> candidates = small_material_faces(
      triangulation, positions, is_wall, alpha * h, exposed, exposed_alpha * h);
    const std::vector<bool> dry =
      drop_dry_wall_triangles ? dry_wall_faces(triangulation, candidates, is_wall) :
                                std::vector<bool>(candidates.size(), false);
    const std::vector<FaceHandle> kept_faces = keep_faces(candidates, dry, shape);
    find_bodies_and_boundary(triangulation, kept_faces, is_wall, shape);
    return shape;
  }
} // namespace PFEM
