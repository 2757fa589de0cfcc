#ifndef pfem_wide_kernels_h
#define pfem_wide_kernels_h

namespace PFEM
{
  /**
   * Dense kernels of the single-precision LDL^T factor (SparseLDLTSingle)
   * in AVX2 and fused multiply-add instructions. They are compiled for
   * those instructions inside the portable build and may be called only
   * where available() says the processor has them; the factor then uses
   * them instead of ShortVectorKernels (or Eigen's loops). They do the
   * same arithmetic in another order, with fused multiply-adds, so a
   * factor differs from theirs by round-off. Matrices are column-major
   * with leading dimension ld.
   */
  namespace WideKernels
  {
    /// An x86-64 processor with AVX2 and FMA (checked once).
    bool
    available();

    /// The dense LDL^T of the first ns columns of the m x m front F (ld =
    /// m) in place, as BasicSparseLDLT's portable panel and update: L11,
    /// D and L21, W = L21 D (nu x ns, ld = nu = m - ns) and the lower
    /// triangle of F22 - L21 W^T. `coefficients` holds at least ns
    /// floats. Throws std::runtime_error on a zero or non-finite pivot.
    void
    factorize_front(float *F, int m, int ns, float *W, float *coefficients);

    /// y[0, rows) -= sum over k < K of L(0 .. rows - 1, k) c[k].
    void
    subtract_columns(float *y, const float *L, int ld, int rows, const float *c, int K);

    /// The dot product of x[0, rows) and y[0, rows).
    float
    dot(const float *x, const float *y, int rows);
  } // namespace WideKernels
} // namespace PFEM

#endif
