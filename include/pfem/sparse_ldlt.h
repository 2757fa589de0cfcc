#ifndef pfem_sparse_ldlt_h
#define pfem_sparse_ldlt_h

#include <pfem/short_vector_kernels.h>
#include <pfem/wide_kernels.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <type_traits>
#include <vector>

namespace PFEM
{
  /**
   * The symbolic phase of a multifrontal supernodal LDL^T factorisation,
   * without pivoting, of a sparse symmetric matrix given in compressed rows
   * (both triangles stored, columns sorted in each row): a fill-reducing
   * order (AMD), the elimination tree, the supernodes (columns of L with
   * the same structure, which the numerical phase treats as dense blocks)
   * and the threads' schedule. It depends only on the pattern, and is the
   * same for a factor in any precision (BasicSparseLDLT).
   */
  class SupernodalStructure
  {
  public:
    bool
    analyzed() const
    {
      return n > 0;
    }

    /// Number of entries of L (unit diagonal included), for reports.
    std::size_t
    factor_entries() const;

    /// Estimated speed-up of factorize() from the threads: the work of all
    /// fronts over that of the busiest thread plus the fronts above the
    /// subtrees (1 with one thread, or where the tree has no useful split).
    double
    estimated_thread_speedup() const
    {
      return thread_speedup;
    }

    /// Whether solve() shares the triangular solves between the threads:
    /// where factorize() does and L has at least parallel_solve_entries
    /// stored entries.
    bool
    solves_in_parallel() const
    {
      return !subtree_roots.empty() && factor_start.back() >= parallel_solve_entries;
    }

    /// Threads for factorize() and solve(), taken into account by analyze().
    unsigned int threads = 1;

    /// The smallest factor whose triangular solves the threads share. On
    /// two threads the mesh-study column's solves at 0.375 mm (13.5 M
    /// entries) take 7% less time shared, those at 0.75 mm (2.4 M) about
    /// as long, and those at 1.5 mm (0.4 M) 5-10% longer: the threads'
    /// start and the solution's cache lines that move between the cores
    /// cost more than half a small solve (doc/benchmark_notes.md).
    std::size_t parallel_solve_entries = 4000000;

    /// Relaxed supernodes: merge a column group into its child's
    /// supernode while it has at most this many columns and at most this
    /// fraction of explicit zeros.
    unsigned int max_relaxed_columns = 16;
    double       relaxed_zeros       = 0.2;

    /// Fronts with at least this many rows below their pivots update the
    /// rest of the front by one blocked matrix product instead of column by
    /// column. The blocked product wins only with wide vector instructions
    /// (a PFEM_NATIVE_ARCH build on an AVX2 or AVX-512 machine: 10-40% off
    /// a factorisation at 0.75 and 0.375 mm); with the default SSE2 build
    /// it does not, and the column loop keeps that build's results.
#ifdef __AVX2__
    int blocked_update_rows = 64;
#else
    int blocked_update_rows = std::numeric_limits<int>::max();
#endif

  protected:
    /// The symbolic phase; returns the largest front's size.
    std::size_t
    analyze_structure(int n, const int *row_start, const int *column);

    int n = 0;

    // Order: permuted index k is original index permutation[k].
    std::vector<int> permutation;

    // The lower triangle of the permuted matrix by columns: the positions
    // of its entries in the value array of factorize().
    std::vector<int> lower_start, lower_source;

    // Supernode s holds the columns first_column[s] .. first_column[s+1]-1
    // of L; its rows (pivots first, sorted) are
    // rows[row_start[s] .. row_start[s+1]), its factor the column-major
    // block at factor_start[s] (diagonal entries: D).
    std::vector<int>         first_column, row_start, rows;
    std::vector<std::size_t> factor_start;

    // Where the lower entries of A go in their supernode's front, and
    // where the rows of a supernode below its pivots go in its parent's.
    std::vector<int> front_index, position_in_parent;

    // Children of each supernode, ascending.
    std::vector<int> children_start, children;

    // The threads' schedule: the roots of the subtrees that the threads
    // share out, most work first (a subtree of root r is the supernodes
    // subtree_first[r] .. r), and the supernodes above them. Those two
    // kinds keep their update matrices in the factor's kept values (from
    // kept_start, kept_size in all) instead of on a thread's stack.
    enum class Role : char
    {
      in_subtree,
      subtree_root,
      above_subtrees
    };
    std::vector<int>         subtree_roots, subtree_first, top_supernodes;
    std::vector<Role>        role;
    std::vector<std::size_t> kept_start;
    std::size_t              kept_size      = 0;
    double                   thread_speedup = 1.;

    // The parallel solve's updates of the rows above the subtrees: those of
    // supernode s from solve_kept_start[s] (none above the subtrees).
    std::vector<std::size_t> solve_kept_start;

    int
    solve_kept_rows(const int s) const
    {
      return solve_kept_start[s + 1] - solve_kept_start[s];
    }

    /// Pivots (columns of L) of supernode s.
    int
    pivot_count(const int s) const
    {
      return first_column[s + 1] - first_column[s];
    }

    /// Rows of supernode s, pivots included: its front is
    /// front_size(s) x front_size(s).
    int
    front_size(const int s) const
    {
      return row_start[s + 1] - row_start[s];
    }

    /// Rows of supernode s below its pivots: its update matrix is
    /// update_size(s) x update_size(s).
    int
    update_size(const int s) const
    {
      return front_size(s) - pivot_count(s);
    }

  private:
    // The parts of analyze_structure() that set members, in the order it
    // calls them.

    /// The permutation of the unknowns from the order of their groups;
    /// returns the first unknown of each ordered group.
    std::vector<int>
    set_permutation(const std::vector<int> &group_start, const std::vector<int> &order);
    /// first_column, rows and the factor's storage of each supernode, from
    /// its groups and its row groups below the pivots; returns the largest
    /// front's size.
    std::size_t
    set_supernode_rows(const std::vector<int> &group_first,
                       const std::vector<int> &first_group,
                       const std::vector<int> &below_start,
                       const std::vector<int> &below);
    /// The lower triangle of the permuted matrix by columns (lower_start,
    /// lower_source); returns the row of each of its entries.
    std::vector<int>
    set_lower_triangle(const int *row_start_in, const int *column);
    /// front_index and position_in_parent.
    void
    locate_front_entries(const std::vector<int>              &lower_row,
                         const std::vector<std::vector<int>> &child_lists);
    void
    set_children(const std::vector<std::vector<int>> &child_lists);
    /// Estimated multiply-adds of each front.
    std::vector<double>
    front_work() const;

    void
    schedule_threads(const std::vector<double> &work);
    /// The work of the subtree of each supernode; sets subtree_first and
    /// the parent of each supernode (-1: a root).
    std::vector<double>
    work_of_subtrees(const std::vector<double> &work, std::vector<int> &parent);
    double
    choose_subtrees(const std::vector<double> &work,
                    const std::vector<double> &subtree_work,
                    const std::vector<int>    &parent,
                    const double               total_work);
    void
    assign_roles(const std::vector<double> &subtree_work);
    void
    set_solve_schedule();
  };


  /**
   * Multifrontal supernodal LDL^T factorisation, without pivoting, of a
   * sparse symmetric matrix given in compressed rows (both triangles
   * stored, columns sorted in each row), with its factor held in Number
   * (double or float). Meant for the symmetric quasi-definite P1-P1 system
   * [A B^T; B -C] (A and C positive definite), which has an LDL^T
   * factorisation for every symmetric ordering.
   *
   * analyze() runs the symbolic phase (SupernodalStructure) on the
   * pattern. factorize() may then be called for any values on that
   * pattern, solve() for any right-hand side. Values, right-hand sides
   * and solutions are double in either precision; a float factor does its
   * arithmetic in float, so its solutions are accurate to about 1e-7 times
   * the condition number and are meant to be refined (refine_solution).
   *
   * With threads > 1 (set before analyze()), the threads of factorize()
   * (from worker_pool(); if it has fewer, the caller takes the rest)
   * share out disjoint subtrees of the elimination tree, and the
   * supernodes above them follow on one thread. Every front is summed and
   * factorised in the same order as with one thread, so the factor is bit
   * for bit the same for any number of threads. solve() shares the same
   * subtrees in both triangular solves and keeps each sum's order, so the
   * solution is bit for bit the same too.
   */
  template <typename Number>
  class BasicSparseLDLT : public SupernodalStructure
  {
  public:
    void
    analyze(int n, const int *row_start, const int *column);

    /// Throws std::runtime_error on a zero or non-finite pivot.
    void
    factorize(const double *value);

    /// x = A^-1 b; x and b may be the same array.
    void
    solve(const double *b, double *x) const;

    /// A float factor on a processor with AVX2 and FMA uses the dense
    /// kernels of WideKernels (found at run time; 20-30% faster on the
    /// mesh-study column's systems, and results that differ by round-off).
    /// false: the kernels of a processor without them (below).
    bool wide_vector_kernels = true;
    /// A float factor without the wide kernels uses those of
    /// ShortVectorKernels (four-float vectors; results that differ from
    /// Eigen's loops by round-off). false: Eigen's loops, as a double
    /// factor does.
    bool short_vector_kernels = true;

  private:
    std::vector<Number> factor;

    // Work space of the numerical phase: one per thread. Update matrices of
    // supernodes whose parent is not yet factorised are on a stack, the
    // children of the next supernode on top.
    struct Workspace
    {
      std::vector<Number> front, block, update_values, coefficients;
      std::size_t         value_top = 0;
    };
    std::vector<Workspace> workspaces;

    // The update matrices of the subtree roots and of the supernodes above
    // them (from kept_start).
    std::vector<Number> kept_values;

    void
    factorize_supernode(int s, const double *value, Workspace &workspace);
    void
    assemble_front(int s, const double *value, Workspace &workspace);
    void
    keep_update(int s, Workspace &workspace);

    bool
    uses_wide_kernels() const
    {
      return std::is_same_v<Number, float> && wide_vector_kernels && WideKernels::available();
    }

    bool
    uses_short_vector_kernels() const
    {
      return std::is_same_v<Number, float> && !uses_wide_kernels() && short_vector_kernels &&
             ShortVectorKernels::available();
    }

    /// The wide or the short kernels rather than Eigen's loops.
    bool
    uses_vector_kernels() const
    {
      return uses_wide_kernels() || uses_short_vector_kernels();
    }

    // The triangular solves (solve()), supernode by supernode.
    template <typename Vector>
    void
    solve_in_parallel(Vector &y) const;
    template <typename Vector>
    void
    forward_supernode(int s, Vector &y, Vector &gathered) const;
    template <typename Vector>
    void
    add_update(int s, const Number *values, int begin, int end, Vector &y) const;
    template <typename Vector>
    void
    backward_supernode(int s, Vector &y, Vector &gathered) const;

    // Their products with the rows of a supernode's factor below its
    // pivots.
    template <typename FactorBlock, typename Segment, typename Vector>
    void
    update_below_pivots(const FactorBlock &L, const Segment &x, Vector &gathered) const;
    template <typename FactorBlock, typename Vector, typename Segment>
    void
    subtract_transposed_below_pivots(const FactorBlock &L, const Vector &g, Segment &&x) const;
  };

  /// The factor in double precision: the default.
  using SparseLDLT = BasicSparseLDLT<double>;
  /// The factor in single precision: half the memory traffic of the dense
  /// front updates, solutions to be refined in double.
  using SparseLDLTSingle = BasicSparseLDLT<float>;


  struct Refinement
  {
    unsigned int steps          = 0;
    double       backward_error = 0.; ///< after the last step
  };

  /**
   * Iterative refinement of x for A x = b (A in compressed rows, n rows),
   * with an approximate inverse apply_inverse(r, dx): dx ~ A^-1 r. Steps
   * x += A^-1 (b - A x) until the normwise backward error
   * |b - A x| / (|A| |x| + |b|) (infinity norms) is at most `tolerance`, at
   * most max_steps of them. A factorisation without pivoting is backward
   * stable on a well-scaled quasi-definite matrix (backward error near
   * 1e-16); this catches the cases where it is not.
   */
  template <typename Inverse>
  Refinement
  refine_solution(const int           n,
                  const int          *row_start,
                  const int          *column,
                  const double       *value,
                  const double       *b,
                  double             *x,
                  const Inverse      &apply_inverse,
                  const double        tolerance,
                  const unsigned int  max_steps)
  {
    std::vector<double> residual(n), correction(n);
    Refinement          result;
    for (;; ++result.steps)
      {
        // |A| and |b| in the same pass as the residual (the same each step).
        double residual_norm = 0., x_norm = 0., A_norm = 0., b_norm = 0.;
        for (int r = 0; r < n; ++r)
          {
            double Ax = 0., row_sum = 0.;
            for (int k = row_start[r]; k < row_start[r + 1]; ++k)
              {
                Ax += value[k] * x[column[k]];
                row_sum += std::abs(value[k]);
              }
            residual[r]   = b[r] - Ax;
            residual_norm = std::max(residual_norm, std::abs(residual[r]));
            x_norm        = std::max(x_norm, std::abs(x[r]));
            A_norm        = std::max(A_norm, row_sum);
            b_norm        = std::max(b_norm, std::abs(b[r]));
          }
        const double scale    = A_norm * x_norm + b_norm;
        result.backward_error = scale > 0. ? residual_norm / scale : 0.;
        if (!(result.backward_error > tolerance) || result.steps == max_steps)
          return result;
        apply_inverse(residual.data(), correction.data());
        for (int r = 0; r < n; ++r)
          x[r] += correction[r];
      }
  }
} // namespace PFEM

#endif
