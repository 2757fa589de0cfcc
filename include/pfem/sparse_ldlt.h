#ifndef pfem_sparse_ldlt_h
#define pfem_sparse_ldlt_h

#include <string>
#include <vector>

namespace PFEM
{
  /**
   * Multifrontal supernodal LDL^T factorisation, without pivoting, of a
   * sparse symmetric matrix given in compressed rows (both triangles
   * stored, columns sorted in each row). Meant for the symmetric
   * quasi-definite P1-P1 system [A B^T; B -C] (A and C positive definite),
   * which has an LDL^T factorisation for every symmetric ordering.
   *
   * analyze() computes a fill-reducing order (AMD), the elimination tree,
   * and the supernodes (columns of L with the same structure, which the
   * numerical phase treats as dense blocks); it depends only on the
   * pattern. factorize() may then be called for any values on that
   * pattern, solve() for any right-hand side.
   */
  class SparseLDLT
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

    bool
    analyzed() const
    {
      return n > 0;
    }

    /// Number of entries of L (unit diagonal included), for reports.
    std::size_t
    factor_entries() const;

    /// Relaxed supernodes: merge a column group into its child's
    /// supernode while it has at most this many columns and at most this
    /// fraction of explicit zeros.
    unsigned int max_relaxed_columns = 16;
    double       relaxed_zeros       = 0.2;

  private:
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
    std::vector<int>         first_column, row_start, rows, n_children;
    std::vector<std::size_t> factor_start;
    std::vector<double>      factor;

    // Where the lower entries of A go in their supernode's front, and
    // where the rows of a supernode below its pivots go in its parent's.
    std::vector<int> front_index, position_in_parent;

    // Work space of the numerical phase.
    std::vector<double> front, block, update_values;
    std::vector<int>    pending_children;
  };
} // namespace PFEM

#endif
