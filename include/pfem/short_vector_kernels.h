#ifndef pfem_short_vector_kernels_h
#define pfem_short_vector_kernels_h

#include <cstddef>

namespace PFEM
{
  /**
   * Dense kernels of the single-precision LDL^T factor (SparseLDLTSingle)
   * in 16-byte vectors of four floats: GCC's and Clang's vector
   * extensions, which every x86-64 processor (SSE2) and every 64-bit ARM
   * one (NEON) runs, so they need no run-time check. The same tiled
   * algorithm as WideKernels in half their width, without fused
   * multiply-adds; a factor differs from theirs by round-off. available()
   * is false where the compiler has no vector extensions; the factor then
   * keeps its Eigen loops. Matrices are column-major with leading
   * dimension ld; the arguments are those of WideKernels.
   */
  namespace ShortVectorKernels
  {
    /// Compiled with the vector extensions.
    bool
    available();

    /// Floats of work space factorize_front() needs for fronts of at most
    /// largest_front rows.
    std::size_t
    workspace_floats(int largest_front);

    /// As WideKernels::factorize_front(), with `workspace` of at least
    /// workspace_floats(m) floats for its `coefficients`.
    void
    factorize_front(float *F, int m, int ns, float *W, float *workspace);

    /// y[0, rows) -= sum over k < K of L(0 .. rows - 1, k) c[k].
    void
    subtract_columns(float *y, const float *L, int ld, int rows, const float *c, int K);

    /// The dot product of x[0, rows) and y[0, rows).
    float
    dot(const float *x, const float *y, int rows);
  } // namespace ShortVectorKernels
} // namespace PFEM

#endif
