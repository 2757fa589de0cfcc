// The alpha shape of compute_alpha_shape() on particle layouts whose answer
// is known from the geometry: full and L-shaped grids, separate blocks, a
// lone particle, material on wall rows, coincident and jittered particles,
// the dry-wall rule and the free-surface alpha across a gap; when a mesh
// built from an alpha shape may be moved instead of rebuilt; and the order
// of its cells.
// Every expected value is computed here from the layout, not by the code
// under test.

#include <pfem/mesh.h>
#include <pfem/remesher.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <random>
#include <utility>

#include "tests.h"

using namespace dealii;
using namespace PFEM;

namespace
{
  constexpr double h     = 0.01;
  constexpr double alpha = 1.2;

  struct Layout
  {
    std::vector<Point<2>> x;
    std::vector<bool>     wall;

    void
    add(const double px, const double py, const bool is_wall = false)
    {
      x.emplace_back(px, py);
      wall.push_back(is_wall);
    }

    // Grid nodes (i h, j h) for i in [i0, i1], j in [j0, j1].
    void
    add_grid(const int  i0,
             const int  i1,
             const int  j0,
             const int  j1,
             const bool is_wall = false)
    {
      for (int j = j0; j <= j1; ++j)
        for (int i = i0; i <= i1; ++i)
          add(i * h, j * h, is_wall);
    }
  };

  // Own formulas, independent of the helpers under test.
  double
  area(const Point<2> &a, const Point<2> &b, const Point<2> &c)
  {
    return 0.5 *
           ((b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]));
  }

  double
  total_area(const AlphaShape &s, const Layout &l)
  {
    double sum = 0;
    for (const auto &t : s.triangles)
      sum += area(l.x[t[0]], l.x[t[1]], l.x[t[2]]);
    return sum;
  }

  bool
  all_ccw(const AlphaShape &s, const Layout &l)
  {
    for (const auto &t : s.triangles)
      if (!(area(l.x[t[0]], l.x[t[1]], l.x[t[2]]) > 0))
        return false;
    return true;
  }

  double
  perimeter(const AlphaShape &s, const Layout &l)
  {
    double sum = 0;
    for (const auto &e : s.boundary_edges)
      sum += l.x[e.first].distance(l.x[e.second]);
    return sum;
  }

  bool
  close(const double a, const double b, const double tol = 1e-12)
  {
    return std::abs(a - b) <= tol * std::abs(b);
  }

  // The parts of the result must agree with each other: in_mesh is exactly
  // the set of triangle vertices, bodies are numbered 0..n_bodies-1, every
  // boundary edge is an edge of a kept triangle, and it is of kind wall iff
  // both ends are wall particles.
  bool
  consistent(const AlphaShape &s, const Layout &l)
  {
    std::vector<bool> used(l.x.size(), false);
    for (const auto &t : s.triangles)
      for (const unsigned int v : t)
        {
          if (v >= l.x.size())
            return false;
          used[v] = true;
        }
    if (used != s.in_mesh || s.body.size() != s.triangles.size())
      return false;
    std::vector<bool> body_seen(s.n_bodies, false);
    for (const unsigned int b : s.body)
      {
        if (b >= s.n_bodies)
          return false;
        body_seen[b] = true;
      }
    if (std::find(body_seen.begin(), body_seen.end(), false) != body_seen.end())
      return false;
    for (const auto &e : s.boundary_edges)
      {
        bool found = false;
        for (const auto &t : s.triangles)
          for (unsigned int k = 0; k < 3; ++k)
            if (t[k] == e.first && t[(k + 1) % 3] == e.second)
              found = true;
        if (!found || (e.kind == BoundaryKind::wall) !=
                        (l.wall[e.first] && l.wall[e.second]))
          return false;
      }
    return true;
  }

  // Area and number of vertices of the convex hull (Andrew's monotone chain).
  std::pair<double, unsigned int>
  convex_hull(std::vector<Point<2>> p)
  {
    std::sort(p.begin(), p.end(), [](const Point<2> &a, const Point<2> &b) {
      return a[0] < b[0] || (a[0] == b[0] && a[1] < b[1]);
    });
    std::vector<Point<2>> hull(2 * p.size());
    unsigned int          k = 0;
    for (unsigned int i = 0; i < p.size(); ++i)
      {
        while (k >= 2 && area(hull[k - 2], hull[k - 1], p[i]) <= 0)
          --k;
        hull[k++] = p[i];
      }
    for (int i = static_cast<int>(p.size()) - 2, lower = k + 1; i >= 0; --i)
      {
        while (k >= static_cast<unsigned int>(lower) &&
               area(hull[k - 2], hull[k - 1], p[i]) <= 0)
          --k;
        hull[k++] = p[i];
      }
    double sum = 0;
    for (unsigned int i = 1; i + 2 < k; ++i)
      sum += area(hull[0], hull[i], hull[i + 1]);
    return {sum, k - 1};
  }

  void
  report(const char *name, const AlphaShape &s, const Layout &l, bool &ccw)
  {
    deallog << name << ": particles " << l.x.size() << ", triangles "
            << s.triangles.size() << ", bodies " << s.n_bodies << ", isolated "
            << s.n_isolated() << ", boundary edges " << s.boundary_edges.size()
            << ", area/h^2 " << total_area(s, l) / (h * h) << std::endl;
    deallog << name << ": consistent: " << PFEMTests::check(consistent(s, l))
            << std::endl;
    ccw = ccw && all_ccw(s, l);
  }



  void
  test_helpers()
  {
    const Point<2> a(0, 0), b(1, 0), c(0, 1);
    deallog << "helpers: circumradius " << circumradius(a, b, c)
            << ", signed areas " << signed_area(a, b, c) << ' '
            << signed_area(a, c, b) << std::endl;
    const bool degenerate = std::isinf(circumradius(a, b, Point<2>(2, 0))) &&
                            std::isinf(circumradius(a, a, b));
    deallog << "helpers: R = sqrt(2)/2, areas +-1/2, degenerate R = inf: "
            << PFEMTests::check(close(circumradius(a, b, c), std::sqrt(0.5)) &&
                                signed_area(a, b, c) == 0.5 &&
                                signed_area(a, c, b) == -0.5 && degenerate)
            << std::endl;
  }



  // 1. A full nx x ny grid: all Delaunay triangles are half cells, kept.
  void
  test_grid(bool &ccw)
  {
    const int nx = 10, ny = 8;
    Layout    l;
    l.add_grid(0, nx - 1, 0, ny - 1);
    const AlphaShape s = compute_alpha_shape(l.x, l.wall, alpha, h);
    report("grid", s, l, ccw);
    deallog << "grid: triangles = 2(nx-1)(ny-1) = " << 2 * (nx - 1) * (ny - 1)
            << ", one body, none isolated, area = (nx-1)(ny-1)h^2, "
            << "perimeter = 2(nx+ny-2)h: "
            << PFEMTests::check(
                 s.triangles.size() == 2u * (nx - 1) * (ny - 1) &&
                 s.n_bodies == 1 && s.n_isolated() == 0 &&
                 close(total_area(s, l), (nx - 1) * (ny - 1) * h * h) &&
                 close(perimeter(s, l), 2 * (nx + ny - 2) * h))
            << std::endl;
  }



  // 2. Two 6x6 blocks with a gap of 3h: no triangle bridges the gap (its
  // circumradius would be at least 1.5h).
  void
  test_two_blocks(bool &ccw)
  {
    Layout l;
    l.add_grid(0, 5, 0, 5);
    l.add_grid(8, 13, 0, 5);
    const AlphaShape s = compute_alpha_shape(l.x, l.wall, alpha, h);
    report("two blocks", s, l, ccw);

    // Area of each body, and on which side of the gap its triangles are.
    std::vector<double> body_area(s.n_bodies, 0.);
    std::vector<int>    side(s.n_bodies, -1);
    bool                one_side = true;
    for (unsigned int t = 0; t < s.triangles.size(); ++t)
      {
        const auto &tri = s.triangles[t];
        body_area[s.body[t]] += area(l.x[tri[0]], l.x[tri[1]], l.x[tri[2]]);
        const int this_side = (l.x[tri[0]][0] > 6.5 * h) ? 1 : 0;
        for (const unsigned int v : tri)
          if ((l.x[v][0] > 6.5 * h) != (this_side == 1))
            one_side = false;
        if (side[s.body[t]] == -1)
          side[s.body[t]] = this_side;
        else if (side[s.body[t]] != this_side)
          one_side = false;
      }
    for (unsigned int b = 0; b < s.n_bodies; ++b)
      deallog << "two blocks: body " << b << " on side " << side[b]
              << ", area/h^2 " << body_area[b] / (h * h) << std::endl;
    deallog << "two blocks: 2 bodies, one per block, each of area 25 h^2: "
            << PFEMTests::check(s.n_bodies == 2 && one_side &&
                                side[0] != side[1] &&
                                close(body_area[0], 25 * h * h) &&
                                close(body_area[1], 25 * h * h))
            << std::endl;
  }



  // 3. A lone particle far from a block is in no triangle.
  void
  test_lone_particle(bool &ccw)
  {
    Layout l;
    l.add_grid(0, 5, 0, 5);
    l.add(20 * h, 20 * h);
    const AlphaShape s = compute_alpha_shape(l.x, l.wall, alpha, h);
    report("lone particle", s, l, ccw);
    deallog << "lone particle: it alone is isolated, block intact: "
            << PFEMTests::check(!s.in_mesh.back() && s.n_isolated() == 1 &&
                                s.n_bodies == 1 &&
                                close(total_area(s, l), 25 * h * h))
            << std::endl;
  }



  // 4. An 8h x 8h square of nodes without the nodes of its upper right 4h x
  // 4h quadrant (i > 4 and j > 4). The three remaining corners of the cell
  // at the re-entrant corner form a right triangle of circumradius h/sqrt(2),
  // which is kept: the shape is the L of 48 cells with that corner
  // chamfered, area 48.5 h^2 and perimeter (30 + sqrt(2)) h along 31 edges.
  // The triangles that would fill the rest of the notch have R >= 1.58h.
  void
  test_l_shape(bool &ccw)
  {
    Layout l;
    for (int j = 0; j <= 8; ++j)
      for (int i = 0; i <= 8; ++i)
        if (i <= 4 || j <= 4)
          l.add(i * h, j * h);
    const AlphaShape s = compute_alpha_shape(l.x, l.wall, alpha, h);
    report("L shape", s, l, ccw);
    deallog << "L shape: perimeter/h " << perimeter(s, l) / h << std::endl;

    const double expected_area = (64 - 16 + 0.5) * h * h;
    const double expected_perimeter =
      (8 + 4 + 3 + 3 + 4 + 8 + std::sqrt(2.)) * h;
    deallog << "L shape: area 48.5 h^2, perimeter (30+sqrt(2)) h, "
            << "31 boundary edges, one body, none isolated: "
            << PFEMTests::check(close(total_area(s, l), expected_area) &&
                                close(perimeter(s, l), expected_perimeter) &&
                                s.boundary_edges.size() == 31 &&
                                s.n_bodies == 1 && s.n_isolated() == 0)
            << std::endl;
  }



  // 6. Material nodes i = 2..9, j = 2..6 on two rows (j = 0, 1) of wall
  // nodes i = 0..13. Triangles between the wall rows have three wall
  // vertices and are dropped; the shape is the material block, the cells
  // below it in the wall-material band, and at each end of the band a half
  // cell (right triangle, R = h/sqrt(2)). Its boundary: wall edges along row
  // 1 from i = 1 to i = 10, free-surface edges on the top, on the sides and
  // on the two chamfers of the half cells.
  void
  test_wall(bool &ccw)
  {
    const int wall_i0 = 0, wall_i1 = 13;
    const int mat_i0 = 2, mat_i1 = 9, mat_j1 = 6;
    Layout    l;
    l.add_grid(wall_i0, wall_i1, 0, 1, /*is_wall=*/true);
    l.add_grid(mat_i0, mat_i1, 2, mat_j1);
    const AlphaShape s = compute_alpha_shape(l.x, l.wall, alpha, h);
    report("wall", s, l, ccw);

    unsigned int n_wall = 0, n_free = 0;
    bool         wall_edges_on_row_1 = true;
    for (const auto &e : s.boundary_edges)
      if (e.kind == BoundaryKind::wall)
        {
          ++n_wall;
          for (const unsigned int v : {e.first, e.second})
            if (!l.wall[v] || l.x[v][1] != 1 * h ||
                l.x[v][0] < (mat_i0 - 1 - 1e-9) * h ||
                l.x[v][0] > (mat_i1 + 1 + 1e-9) * h)
              wall_edges_on_row_1 = false;
        }
      else
        ++n_free;

    bool no_wall_triangle = true;
    for (const auto &t : s.triangles)
      if (l.wall[t[0]] && l.wall[t[1]] && l.wall[t[2]])
        no_wall_triangle = false;

    const int n_cells_x = mat_i1 - mat_i0; // material columns - 1
    const int n_cells_y = mat_j1 - 2 + 1;  // material rows plus the band
    const unsigned int expected_wall      = n_cells_x + 2;
    const unsigned int expected_free      = n_cells_x + 2 * (mat_j1 - 2) + 2;
    const unsigned int expected_triangles = 2 * n_cells_x * n_cells_y + 2;
    // Row 0 entirely, and row 1 outside i = mat_i0-1 .. mat_i1+1.
    const unsigned int expected_isolated =
      (wall_i1 - wall_i0 + 1) + (wall_i1 - wall_i0 + 1) - (n_cells_x + 3);

    deallog << "wall: wall edges " << n_wall << " (expected " << expected_wall
            << "), free-surface edges " << n_free << " (expected "
            << expected_free << ")" << std::endl;
    deallog << "wall: triangles " << expected_triangles << ", isolated "
            << expected_isolated << ", no all-wall triangle, "
            << "wall edges on wall row 1 under the block: "
            << PFEMTests::check(
                 n_wall == expected_wall && n_free == expected_free &&
                 s.triangles.size() == expected_triangles &&
                 s.n_isolated() == expected_isolated && s.n_bodies == 1 &&
                 no_wall_triangle && wall_edges_on_row_1 &&
                 close(total_area(s, l), (n_cells_x * n_cells_y + 1) * h * h))
            << std::endl;
  }



  // Coincident particles: CGAL merges them into one vertex that carries one
  // of the indices; the other particle is isolated.
  void
  test_duplicates(bool &ccw)
  {
    Layout l;
    l.add_grid(0, 5, 0, 5);
    const unsigned int original = 14; // node (2, 2)
    l.add(l.x[original][0], l.x[original][1]);
    const AlphaShape s = compute_alpha_shape(l.x, l.wall, alpha, h);
    report("duplicate", s, l, ccw);
    deallog << "duplicate: one of the pair isolated, block intact: "
            << PFEMTests::check(s.n_isolated() == 1 &&
                                s.in_mesh[original] != s.in_mesh.back() &&
                                s.triangles.size() == 50 &&
                                close(total_area(s, l), 25 * h * h))
            << std::endl;
  }



  // 7. A 20x20 grid jittered by up to 0.1h in each direction, with a fixed
  // seed and a portable mapping of the random integers to [-1, 1). For a
  // large enough alpha the shape is the whole Delaunay triangulation: the
  // convex hull, with 2n - 2 - k triangles for k hull vertices. Note that
  // alpha = 100 is not large enough: the slivers between nearly collinear
  // boundary particles have circumradii of hundreds or thousands of h.
  void
  test_jittered(bool &ccw)
  {
    std::mt19937 gen(12345);
    const auto   jitter = [&]() {
      return 0.1 * h * (2. * (gen() / 4294967296.) - 1.);
    };
    Layout l;
    for (int j = 0; j < 20; ++j)
      for (int i = 0; i < 20; ++i)
        {
          const double dx = jitter();
          const double dy = jitter();
          l.add(i * h + dx, j * h + dy);
        }
    const auto [hull, n_hull] = convex_hull(l.x);
    deallog << "jittered: convex hull area/h^2 " << hull / (h * h)
            << ", hull vertices " << n_hull << std::endl;

    const AlphaShape all = compute_alpha_shape(l.x, l.wall, 1e6, h);
    report("jittered, alpha 1e6", all, l, ccw);
    deallog << "jittered, alpha 1e6: area = convex hull area, "
            << "triangles = 2n-2-k: "
            << PFEMTests::check(close(total_area(all, l), hull) &&
                                all.triangles.size() ==
                                  2 * l.x.size() - 2 - n_hull &&
                                all.boundary_edges.size() == n_hull &&
                                all.n_bodies == 1 && all.n_isolated() == 0)
            << std::endl;

    const AlphaShape s = compute_alpha_shape(l.x, l.wall, alpha, h);
    report("jittered, alpha 1.2", s, l, ccw);
    // Without holes, a triangulation of n points with b on its boundary has
    // 2n - 2 - b triangles.
    deallog << "jittered, alpha 1.2: area within 1% of 361 h^2, one body, "
            << "no holes (triangles = 2n-2-b): "
            << PFEMTests::check(std::abs(total_area(s, l) - 361 * h * h) <=
                                  0.01 * 361 * h * h &&
                                s.n_bodies == 1 && s.n_isolated() == 0 &&
                                s.triangles.size() ==
                                  2 * l.x.size() - 2 - s.boundary_edges.size())
            << std::endl;

    // In between, the shape grows with alpha.
    const AlphaShape mid = compute_alpha_shape(l.x, l.wall, 100., h);
    report("jittered, alpha 100", mid, l, ccw);
    deallog
      << "jittered, alpha 100: between the two, below the hull for this seed: "
      << PFEMTests::check(total_area(s, l) <= total_area(mid, l) &&
                          total_area(mid, l) < hull &&
                          s.triangles.size() <= mid.triangles.size() &&
                          mid.triangles.size() < all.triangles.size())
      << std::endl;
  }
  // 8. Dry wall: a block in the corner of a floor and a left wall that both
  // reach beyond it. Without the dry-wall rule, triangles with two wall
  // vertices span the dry wall above the block and the dry floor ahead of it
  // (area beyond the block's); with it, no kept triangle with two wall
  // vertices has a material-wall edge on the boundary, and the area is the
  // block's up to the one corner cell that the Delaunay diagonal may leave
  // out.
  void
  test_dry_wall(bool &ccw)
  {
    Layout l;
    l.add_grid(0, 10, 0, 0, /*is_wall=*/true); // floor
    l.add_grid(0, 0, 1, 8, /*is_wall=*/true);  // left wall
    l.add_grid(1, 6, 1, 5);                    // block [0, 6h] x [0, 5h]
    const double block = 30 * h * h;

    const AlphaShape wet = compute_alpha_shape(l.x, l.wall, alpha, h, false);
    const AlphaShape dry = compute_alpha_shape(l.x, l.wall, alpha, h, true);
    report("dry wall, rule off", wet, l, ccw);
    report("dry wall, rule on", dry, l, ccw);

    bool dry_contact_left = false;
    for (const auto &e : dry.boundary_edges)
      if (l.wall[e.first] != l.wall[e.second])
        for (const auto &t : dry.triangles)
          {
            const unsigned int n_wall = l.wall[t[0]] + l.wall[t[1]] + l.wall[t[2]];
            const bool has_edge =
              (t[0] == e.first || t[1] == e.first || t[2] == e.first) &&
              (t[0] == e.second || t[1] == e.second || t[2] == e.second);
            if (n_wall == 2 && has_edge)
              dry_contact_left = true;
          }
    deallog << "dry wall: area / h^2 rule off " << total_area(wet, l) / (h * h)
            << ", rule on " << total_area(dry, l) / (h * h) << std::endl;
    deallog << "dry wall: rule off spans dry wall: "
            << PFEMTests::check(total_area(wet, l) > block * (1 + 1e-12)) << std::endl;
    deallog << "dry wall: rule on, no dry contact triangle: "
            << PFEMTests::check(!dry_contact_left) << std::endl;
    deallog << "dry wall: rule on, area of the block: "
            << PFEMTests::check(total_area(dry, l) <= block * (1 + 1e-12) &&
                                total_area(dry, l) >= block - 0.5 * h * h * (1 + 1e-12))
            << std::endl;
  }

  // 9. Free-surface alpha: two 5 x 5 blocks facing each other across a gap
  // of 1.2 h. The triangles across the gap have legs h and 1.2 h, a
  // circumradius of sqrt(1 + 1.44) h / 2 = 0.781 h: within alpha = 1.2, so
  // without the rule they bridge the blocks into one body of area
  // (16 + 16 + 4 * 1.2) h^2. All their vertices are on the blocks' free
  // surfaces (exposed), so with a free-surface alpha of 0.75 they go, and
  // the two blocks stay apart, each of area 16 h^2. The blocks' own corner
  // triangles, of three exposed vertices and R = h / sqrt(2) = 0.707 h, stay.
  void
  test_free_surface_alpha(bool &ccw)
  {
    constexpr double gap = 1.2 * h;
    Layout           l;
    std::vector<bool> exposed;
    for (int block = 0; block < 2; ++block)
      for (int j = 0; j <= 4; ++j)
        for (int i = 0; i <= 4; ++i)
          {
            l.add(block * (4 * h + gap) + i * h, j * h);
            exposed.push_back(i == 0 || i == 4 || j == 0 || j == 4);
          }
    const AlphaShape off = compute_alpha_shape(l.x, l.wall, alpha, h);
    const AlphaShape on  = compute_alpha_shape(l.x, l.wall, alpha, h, false, exposed, 0.75);
    report("free-surface alpha off", off, l, ccw);
    report("free-surface alpha 0.75", on, l, ccw);
    deallog << "free-surface alpha: off, one body of area (32 + 4.8) h^2: "
            << PFEMTests::check(off.n_bodies == 1 &&
                                close(total_area(off, l), (32 + 4 * 1.2) * h * h, 1e-10))
            << std::endl;
    deallog << "free-surface alpha: 0.75, two bodies of 16 h^2 and 32 triangles each: "
            << PFEMTests::check(on.n_bodies == 2 && on.triangles.size() == 64 &&
                                close(total_area(on, l), 32 * h * h, 1e-10))
            << std::endl;
  }

  // Material particles on an nx x ny grid of spacing h, each coordinate
  // jittered by up to 0.2 h, row by row.
  ParticleCloud<2>
  jittered_block(const int nx, const int ny, const unsigned int seed)
  {
    std::mt19937     gen(seed);
    const auto       jitter = [&]() { return 0.2 * h * (2. * (gen() / 4294967296.) - 1.); };
    ParticleCloud<2> particles;
    for (int j = 0; j < ny; ++j)
      for (int i = 0; i < nx; ++i)
        particles.add(Point<2>(i * h + jitter(), j * h + jitter()), ParticleKind::material);
    return particles;
  }


  // 10. A mesh may be moved instead of rebuilt when the new alpha shape has
  // the same triangles on the same particles: a jittered block moved by
  // 1e-4 h keeps its triangles, and the moved mesh has the vertices and cells
  // of a rebuilt one. A particle moved across its neighbour's diagonal, or a
  // removed particle, needs a rebuild.
  void
  test_same_cells()
  {
    ParticleCloud<2>        particles = jittered_block(8, 8, 4321);
    const std::vector<bool> no_wall(particles.size(), false);
    const auto shape = [&]() { return compute_alpha_shape(particles.position, no_wall, alpha, h); };

    ParticleMesh mesh;
    build_mesh(particles, shape(), mesh);
    for (auto &x : particles.position)
      x += Point<2>(1e-4 * h, -0.5e-4 * h);
    const AlphaShape nudged = shape();
    const bool       same   = has_same_cells(mesh, particles, nudged);
    move_mesh(particles, mesh);
    ParticleMesh rebuilt;
    build_mesh(particles, nudged, rebuilt);
    bool identical = mesh.triangulation.n_active_cells() == rebuilt.triangulation.n_active_cells() &&
                     mesh.triangulation.get_vertices() == rebuilt.triangulation.get_vertices();
    for (auto a = mesh.triangulation.begin_active(), b = rebuilt.triangulation.begin_active();
         identical && a != mesh.triangulation.end();
         ++a, ++b)
      for (const unsigned int v : a->vertex_indices())
        identical = identical && a->vertex_index(v) == b->vertex_index(v);
    deallog << "same cells: nudged by 1e-4 h, the same triangles: " << PFEMTests::check(same)
            << std::endl;
    deallog << "same cells: the moved mesh is the rebuilt one: " << PFEMTests::check(identical)
            << std::endl;

    // Particle 9 (interior, (1, 1)) moved onto particle 18 ((2, 2)) and a
    // little beyond it changes the triangles around both.
    const Point<2> start = particles.position[9];
    particles.position[9] += 0.9 * (particles.position[18] - particles.position[9]);
    deallog << "same cells: a particle moved 0.9 of the way to its diagonal neighbour: "
            << PFEMTests::check(!has_same_cells(mesh, particles, shape())) << std::endl;
    particles.position[9] = start;
    deallog << "same cells: moved back, the triangles are the mesh's again: "
            << PFEMTests::check(has_same_cells(mesh, particles, shape())) << std::endl;

    std::vector<bool> remove(particles.size(), false);
    remove.back() = true;
    particles.remove(remove);
    particles.add(Point<2>(7 * h, 7 * h), ParticleKind::material);
    deallog << "same cells: a particle replaced by a new one at its place: "
            << PFEMTests::check(!has_same_cells(mesh, particles, shape())) << std::endl;
  }


  // The particle indices of a mesh's cells, each triple ascending, in the
  // order of the triangulation's cells.
  std::vector<std::array<unsigned int, 3>>
  cell_particles(const ParticleMesh &mesh)
  {
    std::vector<std::array<unsigned int, 3>> cells;
    for (const auto &cell : mesh.triangulation.active_cell_iterators())
      {
        std::array<unsigned int, 3> t;
        for (const unsigned int v : cell->vertex_indices())
          t[v] = mesh.particle_of_vertex[cell->vertex_index(v)];
        std::sort(t.begin(), t.end());
        cells.push_back(t);
      }
    return cells;
  }


  // 11. Remeshing/Cell order = particles: the alpha shape's cells, each once,
  // sorted by their particle indices, with the same area; the order depends
  // on the triangles only, so a moved mesh is still the rebuilt one.
  void
  test_cell_order()
  {
    ParticleCloud<2>        particles = jittered_block(12, 10, 97);
    const std::vector<bool> no_wall(particles.size(), false);
    const auto shape = [&]() { return compute_alpha_shape(particles.position, no_wall, alpha, h); };

    ParticleMesh by_alpha_shape, by_particles;
    build_mesh(particles, shape(), by_alpha_shape, CellOrder::alpha_shape);
    build_mesh(particles, shape(), by_particles, CellOrder::particles);
    const auto alpha_shape_cells = cell_particles(by_alpha_shape);
    const auto particle_cells    = cell_particles(by_particles);
    auto       sorted_cells      = alpha_shape_cells;
    std::sort(sorted_cells.begin(), sorted_cells.end());
    deallog << "cell order: " << particle_cells.size() << " cells, in particle order: "
            << PFEMTests::check(particle_cells == sorted_cells) << std::endl;
    deallog << "cell order: the alpha shape's order differs: "
            << PFEMTests::check(alpha_shape_cells != sorted_cells) << std::endl;
    deallog << "cell order: the same area: "
            << PFEMTests::check(std::abs(by_particles.area - by_alpha_shape.area) <=
                                1e-14 * by_alpha_shape.area)
            << std::endl;

    for (auto &x : particles.position)
      x += Point<2>(-0.5e-4 * h, 1e-4 * h);
    const AlphaShape nudged = shape();
    const bool       same   = has_same_cells(by_particles, particles, nudged);
    move_mesh(particles, by_particles);
    ParticleMesh rebuilt;
    build_mesh(particles, nudged, rebuilt, CellOrder::particles);
    deallog << "cell order: nudged, the moved mesh is the rebuilt one: "
            << PFEMTests::check(same && cell_particles(by_particles) == cell_particles(rebuilt))
            << std::endl;
  }
} // namespace



int
main(int argc, char **argv)
{
  Utilities::MPI::MPI_InitFinalize mpi(argc, argv, 1);
  PFEMTests::LogToOutput           log;

  test_helpers();
  bool ccw = true;
  test_grid(ccw);
  test_two_blocks(ccw);
  test_lone_particle(ccw);
  test_l_shape(ccw);
  test_wall(ccw);
  test_duplicates(ccw);
  test_jittered(ccw);
  test_dry_wall(ccw);
  test_free_surface_alpha(ccw);
  test_same_cells();
  test_cell_order();
  // 5.
  deallog << "all kept triangles counter-clockwise: " << PFEMTests::check(ccw)
          << std::endl;
}
