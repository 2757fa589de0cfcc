// The supernodal LDL^T solver on symmetric quasi-definite matrices with the
// structure of the P1-P1 system, [A B^T; B -C] with three unknowns (two
// velocities, one pressure) per node of a triangulated grid, against a
// known solution: b = K x_exact, and the solve must return x_exact to
// round-off. Variants: Dirichlet nodes (velocity rows reduced to the
// diagonal, so the unknowns of a node no longer share one pattern), two
// disconnected bodies, a new factorisation on the same pattern, fundamental
// supernodes only, two threads in the factorisation and the triangular
// solves (whose solution must be bit for bit that of one, in double and in
// float with each kernel), and a zero pivot, which must be reported. Iterative
// refinement (refine_solution) must repair a factor made inaccurate by a
// small pivot, and report the backward error when it may not refine; and
// it must bring a factor in single precision to double's accuracy. The
// single factor's short vector kernels (four floats) and wide kernels
// (AVX2, where the processor has them) must give the solution of its Eigen
// loops to float accuracy and report a zero pivot too. The threads come
// from a WorkerPool, which must run every job once and rethrow the failure
// of the lowest one.

#include <pfem/sparse_ldlt.h>
#include <pfem/worker_pool.h>

#include <cmath>
#include <map>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

#include "tests.h"

using namespace PFEM;

namespace
{
  /// A symmetric matrix as a map (row, column) -> value.
  using Entries = std::map<std::pair<int, int>, double>;

  /// A deterministic value in [0.5, 1.5) (no library random generator, so
  /// the test is the same everywhere).
  double
  pseudo_random(unsigned int &state)
  {
    state = 1664525u * state + 1013904223u;
    return 0.5 + (state >> 8) / double(1u << 24);
  }

  void
  add_symmetric(Entries &K, const int i, const int j, const double value)
  {
    K[{i, j}] += value;
    if (i != j)
      K[{j, i}] += value;
  }

  /// P1-P1-like system on an nx x ny grid of nodes, split into two bodies
  /// (no coupling across column `gap`) if gap > 0; the nodes of the bottom
  /// row are Dirichlet nodes if `dirichlet`.
  Entries
  saddle_point_matrix(const int nx, const int ny, const int gap, const bool dirichlet)
  {
    unsigned int state = 12345;
    Entries      K;
    const auto   node = [&](const int x, const int y) { return x + nx * y; };
    std::vector<std::pair<int, int>> edges;
    for (int y = 0; y < ny; ++y)
      for (int x = 0; x < nx; ++x)
        {
          if (x + 1 < nx && x + 1 != gap)
            edges.push_back({node(x, y), node(x + 1, y)});
          if (y + 1 < ny)
            edges.push_back({node(x, y), node(x, y + 1)});
          if (x + 1 < nx && y + 1 < ny && x + 1 != gap)
            edges.push_back({node(x, y), node(x + 1, y + 1)});
        }
    for (int i = 0; i < nx * ny; ++i)
      {
        add_symmetric(K, 3 * i, 3 * i, 1. + pseudo_random(state));     // mass/dt
        add_symmetric(K, 3 * i + 1, 3 * i + 1, 1. + pseudo_random(state));
        add_symmetric(K, 3 * i + 2, 3 * i + 2, -0.1 * pseudo_random(state));
      }
    for (const auto &[i, j] : edges)
      {
        // Velocity block: a weighted graph Laplacian (positive definite
        // with the diagonal above); pressure block: minus one; coupling B.
        for (int c = 0; c < 2; ++c)
          {
            const double w = pseudo_random(state);
            add_symmetric(K, 3 * i + c, 3 * i + c, w);
            add_symmetric(K, 3 * j + c, 3 * j + c, w);
            add_symmetric(K, 3 * i + c, 3 * j + c, -w);
          }
        const double w = 0.1 * pseudo_random(state);
        add_symmetric(K, 3 * i + 2, 3 * i + 2, -w);
        add_symmetric(K, 3 * j + 2, 3 * j + 2, -w);
        add_symmetric(K, 3 * i + 2, 3 * j + 2, w);
        for (int c = 0; c < 2; ++c)
          {
            add_symmetric(K, 3 * i + 2, 3 * j + c, pseudo_random(state) - 1.);
            add_symmetric(K, 3 * j + 2, 3 * i + c, pseudo_random(state) - 1.);
          }
      }
    if (dirichlet)
      for (int x = 0; x < nx; ++x)
        for (int c = 0; c < 2; ++c)
          {
            const int row = 3 * node(x, 0) + c;
            for (auto it = K.begin(); it != K.end();)
              if ((it->first.first == row || it->first.second == row) &&
                  it->first.first != it->first.second)
                it = K.erase(it);
              else
                ++it;
          }
    return K;
  }

  struct CompressedRows
  {
    int                 n = 0;
    std::vector<int>    row_start{0}, column;
    std::vector<double> value;
  };

  CompressedRows
  compress(const Entries &K)
  {
    CompressedRows A;
    for (const auto &[position, value] : K)
      {
        while (A.n <= position.first)
          {
            A.row_start.push_back(A.row_start.back());
            ++A.n;
          }
        A.column.push_back(position.second);
        A.value.push_back(value);
        ++A.row_start.back();
      }
    return A;
  }

  std::vector<double>
  multiply(const CompressedRows &A, const std::vector<double> &x)
  {
    std::vector<double> y(A.n, 0.);
    for (int r = 0; r < A.n; ++r)
      for (int e = A.row_start[r]; e < A.row_start[r + 1]; ++e)
        y[r] += A.value[e] * x[A.column[e]];
    return y;
  }

  /// x_exact (a fixed smooth vector) and the solution of A x = A x_exact
  /// by a new factorisation.
  template <typename Solver>
  std::pair<std::vector<double>, std::vector<double>>
  solve_known_system(Solver &solver, const CompressedRows &A)
  {
    std::vector<double> x_exact(A.n);
    for (int i = 0; i < A.n; ++i)
      x_exact[i] = std::sin(0.37 * i) + 0.1;
    const std::vector<double> b = multiply(A, x_exact);
    std::vector<double>       x(A.n);
    solver.factorize(A.value.data());
    solver.solve(b.data(), x.data());
    return {x_exact, x};
  }

  /// |x - x_exact| / |x_exact| (2-norms).
  double
  relative_error(const std::vector<double> &x, const std::vector<double> &x_exact)
  {
    double error = 0., norm = 0.;
    for (int i = 0; i < int(x.size()); ++i)
      {
        error += (x[i] - x_exact[i]) * (x[i] - x_exact[i]);
        norm += x_exact[i] * x_exact[i];
      }
    return std::sqrt(error / norm);
  }

  /// Relative error of the solution of A x = A x_exact.
  template <typename Solver>
  double
  solution_error(Solver &solver, const CompressedRows &A)
  {
    const auto [x_exact, x] = solve_known_system(solver, A);
    return relative_error(x, x_exact);
  }

  void
  check_case(const std::string &name, const Entries &K, SparseLDLT solver = SparseLDLT())
  {
    CompressedRows A = compress(K);
    solver.analyze(A.n, A.row_start.data(), A.column.data());
    dealii::deallog << name << ": " << A.n << " unknowns, relative error below 1e-10: "
                    << PFEMTests::check(solution_error(solver, A) < 1e-10) << std::endl;

    // The same pattern, new values: the analysis is reused.
    for (double &v : A.value)
      v *= 2.;
    dealii::deallog << name << ": refactorised, relative error below 1e-10: "
                    << PFEMTests::check(solution_error(solver, A) < 1e-10) << std::endl;

    // L has at least the entries of the lower triangle of A, and fewer than
    // a dense factor.
    const std::size_t lower = (A.column.size() + A.n) / 2;
    dealii::deallog << name << ": fill between nnz(tril(A)) and dense: "
                    << PFEMTests::check(solver.factor_entries() >= lower &&
                                        solver.factor_entries() <
                                          std::size_t(A.n) * (A.n + 1) / 2)
                    << std::endl;
  }


  /// The solutions of `solver` on one thread and on two, whose threads
  /// take subtrees of the elimination tree in the factorisation and in the
  /// triangular solves (parallel_solve_entries = 0: at any size); the
  /// estimated speed-up of two and whether they solved in parallel.
  template <typename Solver>
  std::tuple<std::vector<double>, std::vector<double>, double, bool>
  solutions_on_one_and_two_threads(const CompressedRows &A, Solver solver)
  {
    std::vector<double> x[2];
    solver.parallel_solve_entries = 0;
    for (const unsigned int threads : {1u, 2u})
      {
        solver.threads = threads;
        solver.analyze(A.n, A.row_start.data(), A.column.data());
        x[threads - 1] = solve_known_system(solver, A).second;
      }
    return {x[0], x[1], solver.estimated_thread_speedup(), solver.solves_in_parallel()};
  }

  /// Two threads: the schedule must split the tree, and the solution must
  /// be bit for bit that of one thread, for the double factor and for the
  /// float one with each of its kernels.
  void
  check_threads(const std::string &name, const Entries &K)
  {
    const CompressedRows A = compress(K);
    const auto [x1, x2, speedup, parallel] = solutions_on_one_and_two_threads(A, SparseLDLT());
    dealii::deallog << name << ", 2 threads: tree split (estimated speed-up above 1.2): "
                    << PFEMTests::check(speedup > 1.2)
                    << ", solved in parallel: " << PFEMTests::check(parallel)
                    << ", solution bit for bit that of 1 thread: "
                    << PFEMTests::check(x1 == x2) << std::endl;
    bool same = true;
    for (const int kernels : {0, 1, 2})
      {
        SparseLDLTSingle single;
        single.short_vector_kernels = kernels >= 1;
        single.wide_vector_kernels  = kernels == 2;
        const auto [y1, y2, single_speedup, single_parallel] =
          solutions_on_one_and_two_threads(A, single);
        same = same && single_parallel && y1 == y2;
      }
    dealii::deallog << name << ", 2 threads, single precision, Eigen, short and wide kernels: "
                    << "solved in parallel, solution bit for bit that of 1 thread: "
                    << PFEMTests::check(same) << std::endl;
  }

  /// Whether factorize() reports a zero pivot: the matrix is n_blocks
  /// copies of [0 1; 1 0], which has no LDL^T factorisation.
  template <typename Solver = SparseLDLT>
  bool
  zero_pivot_reported(const int n_blocks, const unsigned int threads, const bool wide = true)
  {
    Entries K;
    for (int k = 0; k < n_blocks; ++k)
      {
        K[{2 * k, 2 * k + 1}] = K[{2 * k + 1, 2 * k}] = 1.;
        K[{2 * k, 2 * k}] = K[{2 * k + 1, 2 * k + 1}] = 0.;
      }
    const CompressedRows A = compress(K);
    Solver               solver;
    solver.threads             = threads;
    solver.wide_vector_kernels = wide;
    solver.analyze(A.n, A.row_start.data(), A.column.data());
    try
      {
        solver.factorize(A.value.data());
      }
    catch (const std::runtime_error &)
      {
        return true;
      }
    return false;
  }


  /// Backward error of the plain solve and of the refined one for
  /// [eps 1; 1 1] x = b: without pivoting the first pivot eps makes the
  /// factor inaccurate by about 1e-16 / eps.
  std::pair<Refinement, Refinement>
  refined_small_pivot(const double eps)
  {
    Entries K;
    K[{0, 0}] = eps;
    K[{0, 1}] = K[{1, 0}] = K[{1, 1}] = 1.;
    const CompressedRows A = compress(K);
    SparseLDLT           solver;
    solver.analyze(A.n, A.row_start.data(), A.column.data());
    solver.factorize(A.value.data());
    const std::vector<double> b = multiply(A, {1., 2.});
    const auto inverse          = [&](const double *r, double *dx) { solver.solve(r, dx); };
    std::vector<double> x(2);
    solver.solve(b.data(), x.data());
    const Refinement          none  = refine_solution(
      A.n, A.row_start.data(), A.column.data(), A.value.data(), b.data(), x.data(), inverse, 1e-12, 0);
    const Refinement refined = refine_solution(
      A.n, A.row_start.data(), A.column.data(), A.value.data(), b.data(), x.data(), inverse, 1e-12, 5);
    return {none, refined};
  }

  /// The factor in single precision: its solution is accurate to about
  /// 1e-7 (not to double's round-off), and refinement in double brings the
  /// backward error to 1e-12 and the solution to double's accuracy.
  void
  check_single_precision(const std::string &name, const Entries &K)
  {
    const CompressedRows A = compress(K);
    SparseLDLTSingle     solver;
    solver.analyze(A.n, A.row_start.data(), A.column.data());
    auto [x_exact, x]  = solve_known_system(solver, A);
    const double plain = relative_error(x, x_exact);
    dealii::deallog << name << ", single precision: relative error between 1e-10 and 1e-4: "
                    << PFEMTests::check(plain > 1e-10 && plain < 1e-4) << std::endl;

    const std::vector<double> b       = multiply(A, x_exact);
    const auto                inverse = [&](const double *r, double *dx) { solver.solve(r, dx); };
    const Refinement          refined = refine_solution(
      A.n, A.row_start.data(), A.column.data(), A.value.data(), b.data(), x.data(), inverse, 1e-12, 5);
    dealii::deallog << name << ", single precision refined: backward error at most 1e-12 in 1 to "
                    << "5 steps: "
                    << PFEMTests::check(refined.backward_error <= 1e-12 && refined.steps >= 1 &&
                                        refined.steps <= 5)
                    << ", relative error below 1e-10: "
                    << PFEMTests::check(relative_error(x, x_exact) < 1e-10) << std::endl;
  }

  /// The single factor with Eigen's loops, the short vector kernels and
  /// the wide ones (the short ones where the processor has no AVX2): each
  /// accurate to float's precision, and within 1e-5 of Eigen's.
  void
  check_kernels(const std::string &name, const Entries &K)
  {
    const CompressedRows A = compress(K);
    std::vector<double>  x_exact, x[3];
    for (const int kernels : {0, 1, 2})
      {
        SparseLDLTSingle solver;
        solver.short_vector_kernels = kernels >= 1;
        solver.wide_vector_kernels  = kernels == 2;
        solver.analyze(A.n, A.row_start.data(), A.column.data());
        std::tie(x_exact, x[kernels]) = solve_known_system(solver, A);
      }
    bool accurate = true, close = true;
    for (const int kernels : {0, 1, 2})
      {
        accurate = accurate && relative_error(x[kernels], x_exact) < 1e-4;
        close    = close && relative_error(x[kernels], x[0]) < 1e-5;
      }
    dealii::deallog << name << ", single precision, Eigen, short and wide kernels: relative "
                    << "errors below 1e-4: " << PFEMTests::check(accurate)
                    << ", solutions within 1e-5 of Eigen's: " << PFEMTests::check(close)
                    << std::endl;
  }

  void
  check_refinement()
  {
    const auto [plain, refined] = refined_small_pivot(1e-9);
    dealii::deallog << "pivot 1e-9, no refinement step allowed: backward error above 1e-12 "
                       "reported: "
                    << PFEMTests::check(plain.backward_error > 1e-12) << std::endl;
    dealii::deallog << "pivot 1e-9: refined to at most 1e-12 in 1 to 5 steps: "
                    << PFEMTests::check(refined.backward_error <= 1e-12 && refined.steps >= 1 &&
                                        refined.steps <= 5)
                    << std::endl;
  }



  /// A pool of `pool_threads` threads runs five jobs, of which jobs 3 and 1
  /// (if throws) fail: each job must run once, and job 1's failure must be
  /// the one rethrown. Returns whether both held, over 100 rounds.
  bool
  worker_pool_runs_each_job_once(const unsigned int pool_threads, const bool throws)
  {
    WorkerPool pool(pool_threads, std::chrono::microseconds(100));
    for (int round = 0; round < 100; ++round)
      {
        std::vector<int> runs(5, 0);
        std::string      rethrown;
        try
          {
            pool.run(runs.size(), [&](const unsigned int t) {
              ++runs[t];
              if (throws && (t == 3 || t == 1))
                throw std::runtime_error("job " + std::to_string(t));
            });
          }
        catch (const std::runtime_error &failure)
          {
            rethrown = failure.what();
          }
        if (runs != std::vector<int>(5, 1) || rethrown != (throws ? "job 1" : ""))
          return false;
      }
    return true;
  }
} // namespace



int
main()
{
  PFEMTests::LogToOutput log;

  check_case("grid 20x20", saddle_point_matrix(20, 20, 0, false));
  check_case("grid 20x20 with Dirichlet nodes", saddle_point_matrix(20, 20, 0, true));
  check_case("two bodies", saddle_point_matrix(16, 10, 7, true));
  SparseLDLT fundamental;
  fundamental.max_relaxed_columns = 0;
  check_case("fundamental supernodes", saddle_point_matrix(20, 20, 0, true), fundamental);
  // Every front updated by the blocked product (by default only large
  // fronts of a PFEM_NATIVE_ARCH build are).
  SparseLDLT blocked;
  blocked.blocked_update_rows = 1;
  check_case("blocked updates", saddle_point_matrix(20, 20, 0, true), blocked);

  check_threads("grid 40x40 with Dirichlet nodes", saddle_point_matrix(40, 40, 0, true));
  check_threads("two bodies", saddle_point_matrix(16, 10, 7, true));

  dealii::deallog << "zero pivot reported: " << PFEMTests::check(zero_pivot_reported(1, 1))
                  << std::endl;
  dealii::deallog << "zero pivots in 50 blocks, 2 threads: reported: "
                  << PFEMTests::check(zero_pivot_reported(50, 2)) << std::endl;

  for (const unsigned int pool_threads : {1u, 2u})
    for (const bool throws : {false, true})
      dealii::deallog << "worker pool of " << pool_threads << " threads, 5 jobs"
                      << (throws ? ", jobs 1 and 3 failing" : "")
                      << ": each run once" << (throws ? ", job 1's failure rethrown" : "")
                      << ": "
                      << PFEMTests::check(worker_pool_runs_each_job_once(pool_threads, throws))
                      << std::endl;

  check_refinement();
  check_single_precision("grid 20x20 with Dirichlet nodes", saddle_point_matrix(20, 20, 0, true));
  check_kernels("grid 20x20 with Dirichlet nodes", saddle_point_matrix(20, 20, 0, true));
  check_kernels("grid 37x23", saddle_point_matrix(37, 23, 0, false));
  check_kernels("two bodies", saddle_point_matrix(16, 10, 7, true));
  dealii::deallog << "single precision, zero pivot reported: "
                  << PFEMTests::check(zero_pivot_reported<SparseLDLTSingle>(50, 1)) << std::endl;
  dealii::deallog << "single precision, short vector kernels, zero pivot reported: "
                  << PFEMTests::check(zero_pivot_reported<SparseLDLTSingle>(50, 1, false))
                  << std::endl;
}
