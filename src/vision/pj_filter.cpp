#include "holdsite/vision/pj_filter.hpp"

#include <cstring>
#include <string>
#include <type_traits>

#include "holdsite/error.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define HOLDSITE_X86 1
#endif

namespace holdsite {

void PJWindow::validate() const {
  if (W < 1 || W % 2 == 0)
    throw ConfigError("W (window width) must be an odd integer >= 1, got " + std::to_string(W));
  if (Lp < 1 || Lp % 2 == 0)
    throw ConfigError("Lp (plus-band length) must be an odd integer >= 1, got " + std::to_string(Lp));
  if (Lm < 1) throw ConfigError("Lm (minus-band length) must be >= 1, got " + std::to_string(Lm));
  if (W > 4095 || Lm > 4095 || Lp > 4095)
    throw ConfigError("window (W, Lm, Lp) = (" + std::to_string(W) + ", " + std::to_string(Lm) +
                      ", " + std::to_string(Lp) + ") is too large (each at most 4095)");
}

Grid make_grid(const PJWindow& window, int image_width, int image_height, int stride) {
  window.validate();
  if (stride < 1) throw ConfigError("stride must be >= 1, got " + std::to_string(stride));
  const int h = window.margin();
  const int span = 2 * h + 1;
  if (image_width < span || image_height < span)
    throw ConfigError("image of " + std::to_string(image_width) + "x" + std::to_string(image_height) +
                      " pixels is smaller than the filter window, which needs at least " +
                      std::to_string(span) + "x" + std::to_string(span) + " for (W, Lm, Lp) = (" +
                      std::to_string(window.W) + ", " + std::to_string(window.Lm) + ", " +
                      std::to_string(window.Lp) + ")");
  if (image_width > 32767 || image_height > 32767)
    throw ConfigError("image of " + std::to_string(image_width) + "x" + std::to_string(image_height) +
                      " pixels is too large (at most 32767 per side: squared distances stay in 32 bits)");
  Grid g;
  g.x0 = h;
  g.y0 = h;
  g.stride = stride;
  g.width = (image_width - 1 - 2 * h) / stride + 1;
  g.height = (image_height - 1 - 2 * h) / stride + 1;
  return g;
}

PJFilter::PJFilter(const PJWindow& window, int image_width, int image_height, int stride,
                   std::uint32_t max_value)
    : window_(window),
      grid_(make_grid(window, image_width, image_height, stride)),
      width_(image_width),
      height_(image_height) {
  // |numerator| <= max_value · denominator and M = R0 + R90 doubles it: prove it fits int32.
  const long double bound = 2.0L * max_value * static_cast<long double>(window.denominator());
  const long double box = static_cast<long double>(max_value) * window.W * (2.0L * window.Lm + window.Lp);
  if (bound >= 2147483647.0L || box >= 4294967295.0L)
    throw ConfigError("window (W, Lm, Lp) = (" + std::to_string(window.W) + ", " +
                      std::to_string(window.Lm) + ", " + std::to_string(window.Lp) +
                      ") is too large for 32-bit fixed point with input values up to " +
                      std::to_string(max_value) + " (need 4·W·Lm·Lp·max < 2^31)");
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  // Eight spare entries per row: the vector loops may read (never use) past a row's end.
  integral_.assign(iw * (static_cast<std::size_t>(height_) + 1) + 8, 0u);
  d0_.assign(iw + 8, 0u);
  dout_.assign(iw + 8, 0u);
  dplus_.assign(iw + 8, 0u);
  row_.assign(iw + 16, 0u);
  r0_.assign(static_cast<std::size_t>(grid_.size()), 0);
  r90_.assign(static_cast<std::size_t>(grid_.size()), 0);
  mag_.assign(static_cast<std::size_t>(grid_.size()), 0);
  t0_.assign(static_cast<std::size_t>(grid_.size()), 0);
  t9_.assign(static_cast<std::size_t>(grid_.size()), 0);
}

void PJFilter::begin(Gray8View image) {
  src8_ = image.data;
  src16_ = nullptr;
  src_stride_ = image.stride;
  rows_integrated_ = 0;
  next_row_ = 0;
  ops_ = 0;
}

void PJFilter::begin(Gray16View image) {
  src8_ = nullptr;
  src16_ = image.data;
  src_stride_ = image.stride;
  rows_integrated_ = 0;
  next_row_ = 0;
  ops_ = 0;
}

namespace {

#if HOLDSITE_X86
bool have_avx2() {
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
}

// The running sum of one row, eight pixels at a time: an in-register prefix sum (two shifts
// within each 128-bit half, then the low half's total into the high half) plus the carry from
// the previous eight. run[0] = 0, run[x + 1] = g[0] + ... + g[x].
template <typename T>
__attribute__((target("avx2"))) void running_sum_avx2(const T* __restrict g, std::uint32_t* __restrict run, int w) {
  run[0] = 0;
  __m256i carry = _mm256_setzero_si256();
  const __m256i last = _mm256_set1_epi32(7);
  int x = 0;
  for (; x + 8 <= w; x += 8) {
    __m256i v;
    if constexpr (sizeof(T) == 1)
      v = _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(g + x)));
    else
      v = _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(g + x)));
    v = _mm256_add_epi32(v, _mm256_slli_si256(v, 4));
    v = _mm256_add_epi32(v, _mm256_slli_si256(v, 8));
    const __m256i low_total = _mm256_shuffle_epi32(v, 0xFF);
    v = _mm256_add_epi32(v, _mm256_permute2x128_si256(low_total, low_total, 0x08));
    v = _mm256_add_epi32(v, carry);
    carry = _mm256_permutevar8x32_epi32(v, last);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(run + x + 1), v);
  }
  std::uint32_t r = run[x];
  for (; x < w; ++x) run[x + 1] = r += g[x];
}
#endif

// Running sum of eight values plus `carry` (all lanes), which becomes the last lane's sum.
__attribute__((target("avx2"), always_inline)) inline __m256i prefix8(__m256i v, __m256i& carry, __m256i last) {
  v = _mm256_add_epi32(v, _mm256_slli_si256(v, 4));
  v = _mm256_add_epi32(v, _mm256_slli_si256(v, 8));
  const __m256i low_total = _mm256_shuffle_epi32(v, 0xFF);
  v = _mm256_add_epi32(v, _mm256_permute2x128_si256(low_total, low_total, 0x08));
  v = _mm256_add_epi32(v, carry);
  carry = _mm256_permutevar8x32_epi32(v, last);
  return v;
}

// Stride 2: the integral row (above + this row's running sum) written split, even columns at
// [0, n_even), odd ones after, sixteen pixels at a time: two prefix vectors, their lanes sorted
// into odd and even columns by two permutes and two lane swaps.
template <typename T>
__attribute__((target("avx2"))) void integrate_split_avx2(const T* __restrict g, const std::uint32_t* __restrict above,
                                                         std::uint32_t* __restrict out, int w, int n_even) {
  const std::uint32_t* above_odd = above + n_even;
  std::uint32_t* out_odd = out + n_even;
  out[0] = 0;
  __m256i carry = _mm256_setzero_si256();
  const __m256i last = _mm256_set1_epi32(7), sort = _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7);
  int x = 0;
  for (; x + 16 <= w; x += 16) {
    __m256i a, b;
    if constexpr (sizeof(T) == 1) {
      const __m128i bytes = _mm_loadu_si128(reinterpret_cast<const __m128i*>(g + x));
      a = _mm256_cvtepu8_epi32(bytes);
      b = _mm256_cvtepu8_epi32(_mm_srli_si128(bytes, 8));
    } else {
      a = _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(g + x)));
      b = _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(g + x + 8)));
    }
    const __m256i pa = _mm256_permutevar8x32_epi32(prefix8(a, carry, last), sort);  // columns x+1..: odd | even
    const __m256i pb = _mm256_permutevar8x32_epi32(prefix8(b, carry, last), sort);
    const __m256i odd = _mm256_permute2x128_si256(pa, pb, 0x20), even = _mm256_permute2x128_si256(pa, pb, 0x31);
    const int k = x / 2;
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out_odd + k),
                        _mm256_add_epi32(odd, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(above_odd + k))));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + k + 1),
                        _mm256_add_epi32(even, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(above + k + 1))));
  }
  std::uint32_t r = static_cast<std::uint32_t>(_mm256_extract_epi32(carry, 0));
  for (; x < w; ++x) {
    r += g[x];
    const int c = x + 1;
    if (c & 1)
      out_odd[c >> 1] = above_odd[c >> 1] + r;
    else
      out[c >> 1] = above[c >> 1] + r;
  }
}

template <typename T>
void running_sum_scalar(const T* __restrict g, std::uint32_t* __restrict run, int w) {
  std::uint32_t r = 0;
  run[0] = 0;
  for (int x = 0; x < w; ++x) run[x + 1] = r += g[x];
}

template <typename T>
void running_sum(const T* g, std::uint32_t* run, int w) {
#if HOLDSITE_X86
  if (have_avx2()) return running_sum_avx2(g, run, w);
#endif
  running_sum_scalar(g, run, w);
}

}  // namespace

// Hot loops, kept free of aliasing and strides so that they vectorise. target_clones builds an
// AVX2 copy beside the baseline x86-64 one and picks at load time (as OpenCV dispatches its own
// kernels), so the wheel still runs on any x86-64 machine.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define HOLDSITE_HOT __attribute__((target_clones("avx2", "default")))
#else
#define HOLDSITE_HOT
#endif

namespace {

// Integral row = the row above + this row's running sum; natural order, or (stride 2) even
// columns then odd ones.
HOLDSITE_HOT void add_row(const std::uint32_t* __restrict above, const std::uint32_t* __restrict run,
                          std::uint32_t* __restrict out, int n) {
  for (int c = 0; c < n; ++c) out[c] = above[c] + run[c];
}

HOLDSITE_HOT void add_row_split(const std::uint32_t* __restrict above, const std::uint32_t* __restrict run,
                                std::uint32_t* __restrict out, int n_even, int n_odd) {
  for (int k = 0; k < n_even; ++k) out[k] = above[k] + run[2 * k];
  for (int k = 0; k < n_odd; ++k) out[n_even + k] = above[n_even + k] + run[2 * k + 1];
}

HOLDSITE_HOT void row_differences(const std::uint32_t* __restrict a0, const std::uint32_t* __restrict b0,
                                  const std::uint32_t* __restrict ao, const std::uint32_t* __restrict bo,
                                  const std::uint32_t* __restrict ap, const std::uint32_t* __restrict bp,
                                  std::uint32_t* __restrict d0, std::uint32_t* __restrict dout,
                                  std::uint32_t* __restrict dplus, int n) {
  for (int x = 0; x < n; ++x) {
    d0[x] = b0[x] - a0[x];
    dout[x] = bo[x] - ao[x];
    dplus[x] = bp[x] - ap[x];
  }
}

// R0 and R90 numerators at n centres: 2·Lm·P − Lp·(O − P) = (2·Lm + Lp)·P − Lp·O, with P and O
// the plus-band and whole-window sums, each the difference of two column sums read at the
// band's two ends (pointers already offset to the first centre; consecutive centres are
// consecutive entries). Unclipped values, clipped values and M = R0 + R90.
HOLDSITE_HOT void responses(const std::uint32_t* __restrict o0a, const std::uint32_t* __restrict o0b,
                            const std::uint32_t* __restrict p0a, const std::uint32_t* __restrict p0b,
                            const std::uint32_t* __restrict o9a, const std::uint32_t* __restrict o9b,
                            const std::uint32_t* __restrict p9a, const std::uint32_t* __restrict p9b,
                            std::int32_t kp, std::int32_t lp, int n, std::int32_t* __restrict u0,
                            std::int32_t* __restrict u9, std::int32_t* __restrict r0, std::int32_t* __restrict r90,
                            std::int32_t* __restrict mag) {
  for (int i = 0; i < n; ++i) {
    const auto o0 = static_cast<std::int32_t>(o0b[i] - o0a[i]);
    const auto p0 = static_cast<std::int32_t>(p0b[i] - p0a[i]);
    const auto o9 = static_cast<std::int32_t>(o9b[i] - o9a[i]);
    const auto p9 = static_cast<std::int32_t>(p9b[i] - p9a[i]);
    const std::int32_t v0 = kp * p0 - lp * o0;
    const std::int32_t v9 = kp * p9 - lp * o9;
    const std::int32_t c0 = v0 > 0 ? v0 : 0, c9 = v9 > 0 ? v9 : 0;
    u0[i] = v0;
    u9[i] = v9;
    r0[i] = c0;
    r90[i] = c9;
    mag[i] = c0 + c9;
  }
}

}  // namespace

template <typename T>
void PJFilter::integrate_rows_to(int rows) {
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  const T* src = std::is_same<T, std::uint8_t>::value ? reinterpret_cast<const T*>(src8_)
                                                      : reinterpret_cast<const T*>(src16_);
  std::uint32_t* I = integral_.data();
  const int w = width_;
  const bool split = grid_.stride == 2;
  const int n_even = w / 2 + 1, n_odd = (w + 1) / 2;
  for (int y = rows_integrated_; y < rows; ++y) {
    const std::uint32_t* above = I + static_cast<std::size_t>(y) * iw;
    std::uint32_t* out = I + static_cast<std::size_t>(y + 1) * iw;
#if HOLDSITE_X86
    if (split && have_avx2()) {
      integrate_split_avx2(src + static_cast<std::ptrdiff_t>(y) * src_stride_, above, out, w, n_even);
      continue;
    }
#endif
    running_sum(src + static_cast<std::ptrdiff_t>(y) * src_stride_, row_.data(), w);
    if (split)
      add_row_split(above, row_.data(), out, n_even, n_odd);
    else
      add_row(above, row_.data(), out, static_cast<int>(iw));
  }
  ops_ += 2ull * static_cast<std::uint64_t>(width_) * static_cast<std::uint64_t>(rows - rows_integrated_);
  rows_integrated_ = rows;
}

void PJFilter::integrate_until(int rows) {
  if (rows > height_) rows = height_;
  if (rows <= rows_integrated_) return;
  if (src8_ != nullptr)
    integrate_rows_to<std::uint8_t>(rows);
  else
    integrate_rows_to<std::uint16_t>(rows);
}

std::uint32_t PJFilter::box(int x0, int y0, int x1, int y1) const {
  // Direct summation over the image: r0_at/r90_at serve experiments and arbitrary positions.
  std::uint32_t sum = 0;
  for (int y = y0; y < y1; ++y)
    for (int x = x0; x < x1; ++x)
      sum += src8_ != nullptr ? src8_[static_cast<std::ptrdiff_t>(y) * src_stride_ + x]
                              : src16_[static_cast<std::ptrdiff_t>(y) * src_stride_ + x];
  return sum;
}

std::int32_t PJFilter::r0_at(int x, int y) const {
  const int hw = window_.half_width(), hl = window_.half_length(), hp = window_.half_plus();
  const std::uint32_t outer = box(x - hl, y - hw, x + hl + 1, y + hw + 1);
  const std::uint32_t plus = box(x - hp, y - hw, x + hp + 1, y + hw + 1);
  return 2 * window_.Lm * static_cast<std::int32_t>(plus) -
         window_.Lp * static_cast<std::int32_t>(outer - plus);
}

std::int32_t PJFilter::r90_at(int x, int y) const {
  const int hw = window_.half_width(), hl = window_.half_length(), hp = window_.half_plus();
  const std::uint32_t outer = box(x - hw, y - hl, x + hw + 1, y + hl + 1);
  const std::uint32_t plus = box(x - hw, y - hp, x + hw + 1, y + hp + 1);
  return 2 * window_.Lm * static_cast<std::int32_t>(plus) -
         window_.Lp * static_cast<std::int32_t>(outer - plus);
}

bool PJFilter::step() {
  if (done()) return false;
  const int j = next_row_;
  const int cy = grid_.y(j);
  const int hw = window_.half_width(), hl = window_.half_length(), hp = window_.half_plus();
  integrate_until(cy + window_.margin() + 1);

  // Row differences of the integral image are column sums over the window's rows (the paper's
  // buffer B for R0; the plus-band and whole-window column sums for R90); band sums along the
  // row are then differences of those, four reads per filter whatever the window size.
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  const std::uint32_t* I = integral_.data();
  const auto at = [&](int row) { return I + static_cast<std::size_t>(row) * iw; };
  row_differences(at(cy - hw), at(cy + hw + 1), at(cy - hl), at(cy + hl + 1), at(cy - hp), at(cy + hp + 1),
                  d0_.data(), dout_.data(), dplus_.data(), static_cast<int>(iw));

  // Column c of a difference row, for the centres x0 + s·i, i = 0, 1, ...: at stride 2 the row is
  // split (even columns, then odd), so each band end is one contiguous run whatever its parity.
  const int s = grid_.stride, x0 = grid_.x0, n = grid_.width;
  const int n_even = width_ / 2 + 1;
  const auto col = [&](const std::vector<std::uint32_t>& d, int offset) -> const std::uint32_t* {
    const int c = x0 + offset;
    if (s == 2) return d.data() + ((c & 1) ? n_even : 0) + (c >> 1);
    return d.data() + c;
  };
  const std::size_t off = static_cast<std::size_t>(j) * static_cast<std::size_t>(n);
  const std::int32_t kp = 2 * window_.Lm + window_.Lp, lp = window_.Lp;
  if (s <= 2) {
    responses(col(d0_, -hl), col(d0_, hl + 1), col(d0_, -hp), col(d0_, hp + 1), col(dout_, -hw), col(dout_, hw + 1),
              col(dplus_, -hw), col(dplus_, hw + 1), kp, lp, n, t0_.data() + off, t9_.data() + off, r0_.data() + off,
              r90_.data() + off, mag_.data() + off);
  } else {
    // Wider strides (rare): one centre at a time.
    for (int i = 0; i < n; ++i) {
      const int d = s * i;
      const std::uint32_t* a[8] = {col(d0_, d - hl), col(d0_, d + hl + 1), col(d0_, d - hp), col(d0_, d + hp + 1),
                                   col(dout_, d - hw), col(dout_, d + hw + 1), col(dplus_, d - hw), col(dplus_, d + hw + 1)};
      responses(a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], kp, lp, 1, t0_.data() + off + i, t9_.data() + off + i,
                r0_.data() + off + i, r90_.data() + off + i, mag_.data() + off + i);
    }
  }
  ops_ += 3ull * iw + 14ull * static_cast<std::uint64_t>((n - 1) * s + 1) + 3ull * static_cast<std::uint64_t>(n);
  ++next_row_;
  return !done();
}

}  // namespace holdsite
