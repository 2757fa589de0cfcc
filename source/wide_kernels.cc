#include <pfem/wide_kernels.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <stdexcept>

#if defined(__x86_64__) && defined(__GNUC__)
#  include <immintrin.h>
#  define PFEM_WIDE __attribute__((target("avx2,fma")))
#endif

namespace PFEM
{
  namespace WideKernels
  {
#ifdef PFEM_WIDE
    namespace
    {
      /// Mask of the first `rows` lanes (all eight from rows = 8 on).
      PFEM_WIDE inline __m256i
      lane_mask(const int rows)
      {
        return _mm256_cmpgt_epi32(_mm256_set1_epi32(rows),
                                  _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
      }

      PFEM_WIDE void
      subtract_columns_wide(float       *y,
                            const float *L,
                            const int    ld,
                            const int    rows,
                            const float *c,
                            const int    K)
      {
        int r = 0;
        for (; r + 16 <= rows; r += 16)
          {
            __m256 y0 = _mm256_loadu_ps(y + r), y1 = _mm256_loadu_ps(y + r + 8);
            for (int k = 0; k < K; ++k)
              {
                const float *column = L + std::size_t(k) * ld + r;
                const __m256 ck     = _mm256_broadcast_ss(c + k);
                y0                  = _mm256_fnmadd_ps(_mm256_loadu_ps(column), ck, y0);
                y1                  = _mm256_fnmadd_ps(_mm256_loadu_ps(column + 8), ck, y1);
              }
            _mm256_storeu_ps(y + r, y0);
            _mm256_storeu_ps(y + r + 8, y1);
          }
        for (; r < rows; r += 8)
          {
            const __m256i mask = lane_mask(rows - r);
            __m256        y0   = _mm256_maskload_ps(y + r, mask);
            for (int k = 0; k < K; ++k)
              y0 = _mm256_fnmadd_ps(_mm256_maskload_ps(L + std::size_t(k) * ld + r, mask),
                                    _mm256_broadcast_ss(c + k),
                                    y0);
            _mm256_maskstore_ps(y + r, mask, y0);
          }
      }

      PFEM_WIDE float
      dot_wide(const float *x, const float *y, const int rows)
      {
        __m256 sum = _mm256_setzero_ps();
        for (int r = 0; r < rows; r += 8)
          {
            const __m256i mask = lane_mask(rows - r);
            sum = _mm256_fmadd_ps(_mm256_maskload_ps(x + r, mask),
                                  _mm256_maskload_ps(y + r, mask),
                                  sum);
          }
        const __m128 half =
          _mm_add_ps(_mm256_castps256_ps128(sum), _mm256_extractf128_ps(sum, 1));
        const __m128 pair = _mm_add_ps(half, _mm_movehl_ps(half, half));
        return _mm_cvtss_f32(_mm_add_ss(pair, _mm_movehdup_ps(pair)));
      }

      /// y[0, rows) *= a.
      PFEM_WIDE void
      scale_wide(float *y, const int rows, const float a)
      {
        const __m256 factor = _mm256_set1_ps(a);
        for (int r = 0; r < rows; r += 8)
          {
            const __m256i mask = lane_mask(rows - r);
            _mm256_maskstore_ps(y + r, mask, _mm256_mul_ps(_mm256_maskload_ps(y + r, mask), factor));
          }
      }

      /// The panel, left-looking: column j takes the updates of all the
      /// pivots before it at once, with the coefficients d_k L(j, k).
      PFEM_WIDE void
      factorize_panel_wide(float *F, const int m, const int ns, float *W, float *coefficients)
      {
        const int nu = m - ns;
        for (int j = 0; j < ns; ++j)
          {
            float *column = F + std::size_t(j) * m;
            for (int k = 0; k < j; ++k)
              coefficients[k] = F[std::size_t(k) * m + k] * F[std::size_t(k) * m + j];
            subtract_columns_wide(column + j, F + j, m, m - j, coefficients, j);
            const float d = column[j];
            if (!(std::isfinite(d) && d != 0.f))
              throw std::runtime_error("zero or non-finite pivot in the LDL^T factorisation");
            std::copy(column + ns, column + m, W + std::size_t(j) * nu);
            scale_wide(column + j + 1, m - j - 1, 1.f / d);
          }
      }

      /// Columns c0 .. c0 + NC - 1 of F22 -= L21 W^T, lower triangle: the
      /// NC x NC diagonal block entry by entry, the rows below it in tiles
      /// of 16 (then 8) rows by NC columns.
      template <int NC>
      PFEM_WIDE void
      update_columns_wide(float       *F22,
                          const float *L21,
                          const int    ld,
                          const float *W,
                          const int    nu,
                          const int    ns,
                          const int    c0)
      {
        const auto entry = [&](const int row, const int column) -> float & {
          return F22[std::size_t(column) * ld + row];
        };
        const auto w = [&](const int k, const int j) { return W + std::size_t(k) * nu + c0 + j; };
        for (int j = 0; j < NC; ++j)
          for (int r = c0 + j; r < c0 + NC; ++r)
            {
              float sum = entry(r, c0 + j);
              for (int k = 0; k < ns; ++k)
                sum -= L21[std::size_t(k) * ld + r] * *w(k, j);
              entry(r, c0 + j) = sum;
            }
        int r = c0 + NC;
        for (; r + 16 <= nu; r += 16)
          {
            __m256 y[NC][2];
            for (int j = 0; j < NC; ++j)
              {
                y[j][0] = _mm256_loadu_ps(&entry(r, c0 + j));
                y[j][1] = _mm256_loadu_ps(&entry(r + 8, c0 + j));
              }
            for (int k = 0; k < ns; ++k)
              {
                const __m256 l0 = _mm256_loadu_ps(L21 + std::size_t(k) * ld + r);
                const __m256 l1 = _mm256_loadu_ps(L21 + std::size_t(k) * ld + r + 8);
                for (int j = 0; j < NC; ++j)
                  {
                    const __m256 wk = _mm256_broadcast_ss(w(k, j));
                    y[j][0]         = _mm256_fnmadd_ps(l0, wk, y[j][0]);
                    y[j][1]         = _mm256_fnmadd_ps(l1, wk, y[j][1]);
                  }
              }
            for (int j = 0; j < NC; ++j)
              {
                _mm256_storeu_ps(&entry(r, c0 + j), y[j][0]);
                _mm256_storeu_ps(&entry(r + 8, c0 + j), y[j][1]);
              }
          }
        for (; r < nu; r += 8)
          {
            const __m256i mask = lane_mask(nu - r);
            __m256        y[NC];
            for (int j = 0; j < NC; ++j)
              y[j] = _mm256_maskload_ps(&entry(r, c0 + j), mask);
            for (int k = 0; k < ns; ++k)
              {
                const __m256 l0 = _mm256_maskload_ps(L21 + std::size_t(k) * ld + r, mask);
                for (int j = 0; j < NC; ++j)
                  y[j] = _mm256_fnmadd_ps(l0, _mm256_broadcast_ss(w(k, j)), y[j]);
              }
            for (int j = 0; j < NC; ++j)
              _mm256_maskstore_ps(&entry(r, c0 + j), mask, y[j]);
          }
      }

      PFEM_WIDE void
      update_front_wide(float       *F22,
                        const float *L21,
                        const int    ld,
                        const float *W,
                        const int    nu,
                        const int    ns)
      {
        int c0 = 0;
        for (; c0 + 4 <= nu; c0 += 4)
          update_columns_wide<4>(F22, L21, ld, W, nu, ns, c0);
        if (nu - c0 == 3)
          update_columns_wide<3>(F22, L21, ld, W, nu, ns, c0);
        else if (nu - c0 == 2)
          update_columns_wide<2>(F22, L21, ld, W, nu, ns, c0);
        else if (nu - c0 == 1)
          update_columns_wide<1>(F22, L21, ld, W, nu, ns, c0);
      }
    } // namespace


    bool
    available()
    {
      static const bool has_them =
        __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
      return has_them;
    }


    void
    factorize_front(float *F, const int m, const int ns, float *W, float *coefficients)
    {
      factorize_panel_wide(F, m, ns, W, coefficients);
      if (m > ns)
        update_front_wide(F + std::size_t(ns) * m + ns, F + ns, m, W, m - ns, ns);
    }


    void
    subtract_columns(float *y, const float *L, const int ld, const int rows, const float *c, const int K)
    {
      subtract_columns_wide(y, L, ld, rows, c, K);
    }


    float
    dot(const float *x, const float *y, const int rows)
    {
      return dot_wide(x, y, rows);
    }

#else // not x86-64 with GCC or Clang: never available, never called

    bool
    available()
    {
      return false;
    }

    void
    factorize_front(float *, int, int, float *, float *)
    {
      throw std::logic_error("WideKernels called on a processor without them");
    }

    void
    subtract_columns(float *, const float *, int, int, const float *, int)
    {
      throw std::logic_error("WideKernels called on a processor without them");
    }

    float
    dot(const float *, const float *, int)
    {
      throw std::logic_error("WideKernels called on a processor without them");
    }
#endif
  } // namespace WideKernels
} // namespace PFEM
