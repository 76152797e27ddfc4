#include "holdsite/vision/pj_filter.hpp"

#include <cstring>
#include <string>
#include <type_traits>

#include "holdsite/error.hpp"

#if defined(__SSE2__)
#include <emmintrin.h>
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
  integral_.assign(iw * (static_cast<std::size_t>(height_) + 1), 0u);
  d0_.assign(iw, 0u);
  dout_.assign(iw, 0u);
  dplus_.assign(iw, 0u);
  r0_.assign(static_cast<std::size_t>(grid_.size()), 0);
  r90_.assign(static_cast<std::size_t>(grid_.size()), 0);
  mag_.assign(static_cast<std::size_t>(grid_.size()), 0);
  t0_.assign(iw, 0);
  t9_.assign(iw, 0);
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
// One row of the integral image. Restrict-qualified locals: with members in the loop the
// compiler must assume the stores alias them (uint32 may alias int) and reloads every pixel.
template <typename T>
void integrate_row(const T* __restrict g, const std::uint32_t* __restrict above, std::uint32_t* __restrict out, int w) {
  std::uint32_t run = 0;
  out[0] = 0;
  for (int x = 0; x < w; ++x) {
    run += g[x];
    out[x + 1] = above[x + 1] + run;
  }
}

#if defined(__SSE2__)
// 8-bit rows: the running sum four pixels at a time (an in-register prefix sum plus the carry from
// the previous four), which removes most of the per-pixel instructions of the serial loop.
template <>
void integrate_row<std::uint8_t>(const std::uint8_t* __restrict g, const std::uint32_t* __restrict above,
                                 std::uint32_t* __restrict out, int w) {
  out[0] = 0;
  const __m128i zero = _mm_setzero_si128();
  __m128i carry = zero;
  int x = 0;
  for (; x + 4 <= w; x += 4) {
    std::int32_t four;
    std::memcpy(&four, g + x, 4);
    __m128i v = _mm_unpacklo_epi16(_mm_unpacklo_epi8(_mm_cvtsi32_si128(four), zero), zero);
    v = _mm_add_epi32(v, _mm_slli_si128(v, 4));
    v = _mm_add_epi32(v, _mm_slli_si128(v, 8));
    v = _mm_add_epi32(v, carry);
    carry = _mm_shuffle_epi32(v, 0xFF);
    const __m128i up = _mm_loadu_si128(reinterpret_cast<const __m128i*>(above + x + 1));
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + x + 1), _mm_add_epi32(v, up));
  }
  std::uint32_t run = static_cast<std::uint32_t>(_mm_cvtsi128_si32(carry));
  for (; x < w; ++x) {
    run += g[x];
    out[x + 1] = above[x + 1] + run;
  }
}
#endif
}  // namespace

template <typename T>
void PJFilter::integrate_rows_to(int rows) {
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  const T* src = std::is_same<T, std::uint8_t>::value ? reinterpret_cast<const T*>(src8_)
                                                      : reinterpret_cast<const T*>(src16_);
  std::uint32_t* I = integral_.data();
  const int w = width_;
  const std::ptrdiff_t stride = src_stride_;
  for (int y = rows_integrated_; y < rows; ++y)
    integrate_row(src + static_cast<std::ptrdiff_t>(y) * stride, I + static_cast<std::size_t>(y) * iw,
                  I + static_cast<std::size_t>(y + 1) * iw, w);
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
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  const std::uint32_t* I = integral_.data();
  return I[y1 * iw + x1] - I[y0 * iw + x1] - I[y1 * iw + x0] + I[y0 * iw + x0];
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

// Hot loops, kept free of aliasing and strides so that they vectorise. target_clones builds an
// AVX2 copy beside the baseline x86-64 one and picks at load time (as OpenCV dispatches its own
// kernels), so the wheel still runs on any x86-64 machine.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__)
#define HOLDSITE_HOT __attribute__((target_clones("avx2", "default")))
#else
#define HOLDSITE_HOT
#endif

namespace {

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

// Clipped R0 and R90 numerators at every centre x in [xa, xa + n): 2·Lm·P − Lp·(O − P)
// = (2·Lm + Lp)·P − Lp·O, with P and O the plus-band and whole-window sums.
HOLDSITE_HOT void row_responses(const std::uint32_t* __restrict d0, const std::uint32_t* __restrict dout,
                                const std::uint32_t* __restrict dplus, int xa, int n, int hl, int hw, int hp,
                                std::int32_t kp, std::int32_t lp, std::int32_t* __restrict t0,
                                std::int32_t* __restrict t9) {
  for (int k = 0; k < n; ++k) {
    const int x = xa + k;
    const auto o0 = static_cast<std::int32_t>(d0[x + hl + 1] - d0[x - hl]);
    const auto p0 = static_cast<std::int32_t>(d0[x + hp + 1] - d0[x - hp]);
    const auto o9 = static_cast<std::int32_t>(dout[x + hw + 1] - dout[x - hw]);
    const auto p9 = static_cast<std::int32_t>(dplus[x + hw + 1] - dplus[x - hw]);
    const std::int32_t v0 = kp * p0 - lp * o0;
    const std::int32_t v9 = kp * p9 - lp * o9;
    t0[k] = v0 > 0 ? v0 : 0;
    t9[k] = v9 > 0 ? v9 : 0;
  }
}

void subsample(const std::int32_t* __restrict t0, const std::int32_t* __restrict t9, int s, int n,
               std::int32_t* __restrict r0, std::int32_t* __restrict r90, std::int32_t* __restrict mag) {
  for (int i = 0; i < n; ++i) {
    const std::int32_t a = t0[i * s], b = t9[i * s];
    r0[i] = a;
    r90[i] = b;
    mag[i] = a + b;
  }
}

}  // namespace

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

  // Every centre of the row at full resolution (contiguous, vectorised), then every stride-th.
  const int s = grid_.stride;
  const int n = (grid_.width - 1) * s + 1;
  row_responses(d0_.data(), dout_.data(), dplus_.data(), grid_.x0, n, hl, hw, hp, 2 * window_.Lm + window_.Lp,
                window_.Lp, t0_.data(), t9_.data());
  subsample(t0_.data(), t9_.data(), s, grid_.width, r0_.data() + static_cast<std::size_t>(j) * grid_.width,
            r90_.data() + static_cast<std::size_t>(j) * grid_.width, mag_.data() + static_cast<std::size_t>(j) * grid_.width);
  ops_ += 3ull * iw + 14ull * static_cast<std::uint64_t>(n) + 3ull * static_cast<std::uint64_t>(grid_.width);
  ++next_row_;
  return !done();
}

}  // namespace holdsite
