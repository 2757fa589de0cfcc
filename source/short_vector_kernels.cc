#include <pfem/short_vector_kernels.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <stdexcept>

namespace PFEM
{
  namespace ShortVectorKernels
  {
#if defined(__GNUC__)
    namespace
    {
      using Float4 = float __attribute__((vector_size(16)));

      inline Float4
      load(const float *p)
      {
        Float4 v;
        std::memcpy(&v, p, sizeof v);
        return v;
      }

      inline void
      store(float *p, const Float4 v)
      {
        std::memcpy(p, &v, sizeof v);
      }

      inline Float4
      splat(const float a)
      {
        return Float4{a, a, a, a};
      }


      /// y[0, rows) -= sum over k < K of L(0 .. rows - 1, k) c_k, with
      /// coefficient(k) = c_k in every lane.
      template <typename Coefficient>
      void
      subtract_columns_short(float            *y,
                             const float      *L,
                             const int         ld,
                             const int         rows,
                             const Coefficient coefficient,
                             const int         K)
      {
        int r = 0;
        for (; r + 8 <= rows; r += 8)
          {
            Float4 y0 = load(y + r), y1 = load(y + r + 4);
            for (int k = 0; k < K; ++k)
              {
                const float *column = L + std::size_t(k) * ld + r;
                const Float4 ck     = coefficient(k);
                y0 -= load(column) * ck;
                y1 -= load(column + 4) * ck;
              }
            store(y + r, y0);
            store(y + r + 4, y1);
          }
        for (; r + 4 <= rows; r += 4)
          {
            Float4 y0 = load(y + r);
            for (int k = 0; k < K; ++k)
              y0 -= load(L + std::size_t(k) * ld + r) * coefficient(k);
            store(y + r, y0);
          }
        for (; r < rows; ++r)
          {
            float sum = y[r];
            for (int k = 0; k < K; ++k)
              sum -= L[std::size_t(k) * ld + r] * coefficient(k)[0];
            y[r] = sum;
          }
      }


      /// The first 16-byte boundary in `floats` (which has 3 floats to spare).
      Float4 *
      aligned(float *floats)
      {
        const std::uintptr_t address = reinterpret_cast<std::uintptr_t>(floats);
        return reinterpret_cast<Float4 *>((address + 15) & ~std::uintptr_t(15));
      }


      float
      dot_short(const float *x, const float *y, const int rows)
      {
        Float4 sum0 = splat(0.f), sum1 = splat(0.f);
        int    r = 0;
        for (; r + 8 <= rows; r += 8)
          {
            sum0 += load(x + r) * load(y + r);
            sum1 += load(x + r + 4) * load(y + r + 4);
          }
        for (; r + 4 <= rows; r += 4)
          sum0 += load(x + r) * load(y + r);
        const Float4 sum  = sum0 + sum1;
        float        tail = (sum[0] + sum[2]) + (sum[1] + sum[3]);
        for (; r < rows; ++r)
          tail += x[r] * y[r];
        return tail;
      }


      void
      scale_short(float *y, const int rows, const float a)
      {
        const Float4 factor = splat(a);
        int          r      = 0;
        for (; r + 4 <= rows; r += 4)
          store(y + r, load(y + r) * factor);
        for (; r < rows; ++r)
          y[r] *= a;
      }


      /// The panel, left-looking, as in WideKernels; `splats` holds ns
      /// vectors.
      void
      factorize_panel_short(float *F, const int m, const int ns, float *W, Float4 *splats)
      {
        const int nu = m - ns;
        for (int j = 0; j < ns; ++j)
          {
            float *column = F + std::size_t(j) * m;
            for (int k = 0; k < j; ++k)
              splats[k] = splat(F[std::size_t(k) * m + k] * F[std::size_t(k) * m + j]);
            subtract_columns_short(
              column + j, F + j, m, m - j, [splats](const int k) { return splats[k]; }, j);
            const float d = column[j];
            if (!(std::isfinite(d) && d != 0.f))
              throw std::runtime_error("zero or non-finite pivot in the LDL^T factorisation");
            std::copy(column + ns, column + m, W + std::size_t(j) * nu);
            scale_short(column + j + 1, m - j - 1, 1.f / d);
          }
      }


      /// Entry (row, column) of F22 -= L21 W^T on its own.
      void
      update_entry(float       *F22,
                   const float *L21,
                   const int    ld,
                   const float *W,
                   const int    nu,
                   const int    ns,
                   const int    row,
                   const int    column)
      {
        float sum = F22[std::size_t(column) * ld + row];
        for (int k = 0; k < ns; ++k)
          sum -= L21[std::size_t(k) * ld + row] * W[std::size_t(k) * nu + column];
        F22[std::size_t(column) * ld + row] = sum;
      }


      /// Rows r .. r + 4V - 1 of the four columns c0 .. c0 + 3 of
      /// F22 -= L21 W^T, with w[4k + j] = W(c0 + j, k) in every lane. With
      /// `diagonal` (r = c0) the first vector of column c0 + j keeps its
      /// lanes above the diagonal, i < j, as they were.
      template <int V>
      inline void
      update_tile(float        *F22,
                  const float  *L21,
                  const int     ld,
                  const Float4 *w,
                  const int     ns,
                  const int     c0,
                  const int     r,
                  const bool    diagonal)
      {
        using Int4       = int __attribute__((vector_size(16)));
        const auto entry = [&](const int row, const int j) {
          return F22 + std::size_t(c0 + j) * ld + row;
        };
        Float4 y[4][V];
        for (int j = 0; j < 4; ++j)
          for (int v = 0; v < V; ++v)
            y[j][v] = load(entry(r + 4 * v, j));
        const auto below = [](const int j) { return Int4{0, 1, 2, 3} >= j; };
        if (diagonal) // the lanes above start from zero, not from stale values
          for (int j = 1; j < 4; ++j)
            y[j][0] = reinterpret_cast<Float4>(reinterpret_cast<Int4>(y[j][0]) & below(j));
        for (int k = 0; k < ns; ++k)
          {
            Float4 l[V];
            for (int v = 0; v < V; ++v)
              l[v] = load(L21 + std::size_t(k) * ld + r + 4 * v);
            for (int j = 0; j < 4; ++j)
              for (int v = 0; v < V; ++v)
                y[j][v] -= l[v] * w[4 * k + j];
          }
        if (diagonal)
          for (int j = 1; j < 4; ++j)
            {
              const Int4 kept = reinterpret_cast<Int4>(load(entry(r, j)));
              y[j][0]         = reinterpret_cast<Float4>(
                (reinterpret_cast<Int4>(y[j][0]) & below(j)) | (kept & ~below(j)));
            }
        for (int j = 0; j < 4; ++j)
          for (int v = 0; v < V; ++v)
            store(entry(r + 4 * v, j), y[j][v]);
      }


      /// Columns c0 .. c0 + 3 of F22 -= L21 W^T, lower triangle, the
      /// diagonal block with the rows below it; `w` holds 4 ns vectors.
      void
      update_four_columns(float       *F22,
                          const float *L21,
                          const int    ld,
                          const float *W,
                          const int    nu,
                          const int    ns,
                          const int    c0,
                          Float4      *w)
      {
        for (int k = 0; k < ns; ++k)
          for (int j = 0; j < 4; ++j)
            w[4 * k + j] = splat(W[std::size_t(k) * nu + c0 + j]);
        // The diagonal block in the first tile, of 8 rows if they fit.
        const int first_rows = nu - c0 >= 8 ? 8 : 4;
        if (first_rows == 8)
          update_tile<2>(F22, L21, ld, w, ns, c0, c0, true);
        else
          update_tile<1>(F22, L21, ld, w, ns, c0, c0, true);
        int r = c0 + first_rows;
        for (; r + 8 <= nu; r += 8)
          update_tile<2>(F22, L21, ld, w, ns, c0, r, false);
        for (; r + 4 <= nu; r += 4)
          update_tile<1>(F22, L21, ld, w, ns, c0, r, false);
        for (; r < nu; ++r)
          for (int j = 0; j < 4; ++j)
            update_entry(F22, L21, ld, W, nu, ns, r, c0 + j);
      }


      /// F22 -= L21 W^T, lower triangle: four columns at a time, the last
      /// one to three columns' triangle entry by entry.
      void
      update_front_short(float       *F22,
                         const float *L21,
                         const int    ld,
                         const float *W,
                         const int    nu,
                         const int    ns,
                         Float4      *w)
      {
        int c0 = 0;
        for (; c0 + 4 <= nu; c0 += 4)
          update_four_columns(F22, L21, ld, W, nu, ns, c0, w);
        for (int c = c0; c < nu; ++c)
          for (int r = c; r < nu; ++r)
            update_entry(F22, L21, ld, W, nu, ns, r, c);
      }
    } // namespace


    bool
    available()
    {
      return true;
    }


    std::size_t
    workspace_floats(const int largest_front)
    {
      return 16 * std::size_t(largest_front) + 3; // four vectors a pivot, aligned
    }


    void
    factorize_front(float *F, const int m, const int ns, float *W, float *workspace)
    {
      factorize_panel_short(F, m, ns, W, aligned(workspace));
      if (m > ns)
        update_front_short(F + std::size_t(ns) * m + ns, F + ns, m, W, m - ns, ns, aligned(workspace));
    }


    void
    subtract_columns(float *y, const float *L, const int ld, const int rows, const float *c, const int K)
    {
      subtract_columns_short(
        y, L, ld, rows, [c](const int k) { return splat(c[k]); }, K);
    }


    float
    dot(const float *x, const float *y, const int rows)
    {
      return dot_short(x, y, rows);
    }

#else // no vector extensions: never available, never called

    bool
    available()
    {
      return false;
    }

    std::size_t
    workspace_floats(int)
    {
      return 0;
    }

    void
    factorize_front(float *, int, int, float *, float *)
    {
      throw std::logic_error("ShortVectorKernels called without vector extensions");
    }

    void
    subtract_columns(float *, const float *, int, int, const float *, int)
    {
      throw std::logic_error("ShortVectorKernels called without vector extensions");
    }

    float
    dot(const float *, const float *, int)
    {
      throw std::logic_error("ShortVectorKernels called without vector extensions");
    }
#endif
  } // namespace ShortVectorKernels
} // namespace PFEM
