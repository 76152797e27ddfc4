#include "holdsite/vision/orientation.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "holdsite/error.hpp"
#include "holdsite/units.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

namespace holdsite {

namespace {
constexpr double kDeg = kDegPerRad;

double wrap180(double a) {
  if (!(std::fabs(a) < 180.0)) a = std::fmod(a, 180.0);  // fmod returns |a| < 180 unchanged
  if (a < 0.0) a += 180.0;
  if (a >= 180.0) a -= 180.0;
  return a;
}
}  // namespace

RotatedPJ::RotatedPJ(const PJWindow& window, double angle_deg) : window_(window), angle_deg_(angle_deg) {
  window.validate();
  const double t = angle_deg / kDeg;
  const double c = std::cos(t), s = std::sin(t);
  const int hl = window.half_length(), hw = window.half_width(), hp = window.half_plus();
  // Offsets reach at most sqrt(hl² + hw²) + 1 from the centre: a dense scratch square.
  const int r = static_cast<int>(std::ceil(std::sqrt(double(hl) * hl + double(hw) * hw))) + 2;
  const int side = 2 * r + 1;
  std::vector<std::int64_t> dense(static_cast<std::size_t>(side) * side, 0);
  std::vector<char> used(dense.size(), 0);
  const auto add = [&](int dx, int dy, std::int64_t w) {
    const std::size_t k = static_cast<std::size_t>(dy + r) * side + static_cast<std::size_t>(dx + r);
    dense[k] += w;
    used[k] = 1;
  };
  for (int v = -hw; v <= hw; ++v) {
    for (int u = -hl; u <= hl; ++u) {
      const double ox = u * c - v * s;
      const double oy = u * s + v * c;
      const double fx0 = std::floor(ox), fy0 = std::floor(oy);
      const double fx = ox - fx0, fy = oy - fy0;
      const auto w10 = static_cast<std::int64_t>(std::lround(fx * (1.0 - fy) * 65536.0));
      const auto w01 = static_cast<std::int64_t>(std::lround((1.0 - fx) * fy * 65536.0));
      const auto w11 = static_cast<std::int64_t>(std::lround(fx * fy * 65536.0));
      const std::int64_t w00 = 65536 - w10 - w01 - w11;
      const std::int64_t band = std::abs(u) <= hp ? 2LL * window.Lm : -static_cast<std::int64_t>(window.Lp);
      const int dx = static_cast<int>(fx0), dy = static_cast<int>(fy0);
      add(dx, dy, band * w00);
      add(dx + 1, dy, band * w10);
      add(dx, dy + 1, band * w01);
      add(dx + 1, dy + 1, band * w11);
    }
  }
  int reach = 0;
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const std::size_t k = static_cast<std::size_t>(dy + r) * side + static_cast<std::size_t>(dx + r);
      if (used[k] && dense[k] != 0) {
        kernel_.push_back(Entry{dx, dy, dense[k]});
        reach = std::max(reach, std::max(std::abs(dx), std::abs(dy)));
      }
    }
  reach_ = reach;
}

template <typename T>
std::int64_t RotatedPJ::numerator_q16(ImageView<T> img, int cx, int cy) const {
  std::int64_t sum = 0;
  if (cx - reach_ >= 0 && cy - reach_ >= 0 && cx + reach_ < img.width && cy + reach_ < img.height) {
    const T* centre = img.row(cy) + cx;
    for (const Entry& e : kernel_) sum += e.weight * centre[e.dy * img.stride + e.dx];
  } else {
    // Near an edge, reads take the nearest edge pixel.
    for (const Entry& e : kernel_) {
      const int x = std::clamp(cx + e.dx, 0, img.width - 1);
      const int y = std::clamp(cy + e.dy, 0, img.height - 1);
      sum += e.weight * img.row(y)[x];
    }
  }
  return sum;
}

template std::int64_t RotatedPJ::numerator_q16<std::uint8_t>(Gray8View, int, int) const;
template std::int64_t RotatedPJ::numerator_q16<std::uint16_t>(Gray16View, int, int) const;

double HarmonicPJ::profile(const PJWindow& w, double r) {
  // By the window's two mirror symmetries, f1 = (4/π)·∫ over the first quadrant. There, with
  // u = r·cos ψ and v = r·sin ψ: v ≤ W/2 ⇔ ψ ≤ ψv; u ≤ Lp/2 ⇔ ψ ≥ ψp; u ≤ Lp/2 + Lm ⇔ ψ ≥ ψo.
  // The plus band is the arc [ψp, ψv], the minus band [ψo, min(ψp, ψv)]; ∫cos 2ψ = sin 2ψ / 2.
  if (!(r > 0.0)) return 0.0;
  const double half_w = 0.5 * w.W, half_p = 0.5 * w.Lp, half_o = 0.5 * w.Lp + w.Lm;
  const double pv = std::asin(std::min(1.0, half_w / r));
  const double pp = std::acos(std::min(1.0, half_p / r));
  const double po = std::acos(std::min(1.0, half_o / r));
  const auto F = [](double p) { return 0.5 * std::sin(2.0 * p); };
  const double plus = pv > pp ? F(pv) - F(pp) : 0.0;
  const double top = std::min(pp, pv);
  const double minus = top > po ? F(top) - F(po) : 0.0;
  const double wp = 1.0 / (static_cast<double>(w.W) * w.Lp), wm = -1.0 / (2.0 * w.W * w.Lm);
  return 4.0 / kPi * (wp * plus + wm * minus);
}

HarmonicPJ::HarmonicPJ(const PJWindow& window) {
  window.validate();
  // f1 vanishes beyond the window's corner radius; pixels reaching past it stay zero.
  const double corner = std::hypot(window.Lp * 0.5 + window.Lm, window.W * 0.5);
  radius_ = static_cast<int>(std::ceil(corner));
  const int side = 2 * radius_ + 1;
  pitch_ = (side + 7) / 8 * 8;
  kc_.assign(static_cast<std::size_t>(side) * pitch_, 0.0f);
  ks_.assign(kc_.size(), 0.0f);
  constexpr int kSub = 4;  // points per pixel side: the pixel's area average
  for (int dy = -radius_; dy <= radius_; ++dy)
    for (int dx = -radius_; dx <= radius_; ++dx) {
      double c = 0.0, s = 0.0;
      for (int j = 0; j < kSub; ++j)
        for (int i = 0; i < kSub; ++i) {
          const double x = dx + (i + 0.5) / kSub - 0.5, y = dy + (j + 0.5) / kSub - 0.5;
          const double r2 = x * x + y * y;
          const double f = profile(window, std::sqrt(r2));
          c += f * (x * x - y * y) / r2;  // cos 2ψ
          s += f * 2.0 * x * y / r2;      // sin 2ψ
        }
      const std::size_t k = static_cast<std::size_t>(dy + radius_) * pitch_ + static_cast<std::size_t>(dx + radius_);
      kc_[k] = static_cast<float>(c / (kSub * kSub));
      ks_[k] = static_cast<float>(s / (kSub * kSub));
      taps_ += (kc_[k] != 0.0f || ks_[k] != 0.0f) ? 1 : 0;
    }
  for (int r = 0; r < side; ++r) {
    int lo = side, hi = 0;
    for (int c = 0; c < side; ++c) {
      const std::size_t k = static_cast<std::size_t>(r) * pitch_ + static_cast<std::size_t>(c);
      if (kc_[k] != 0.0f || ks_[k] != 0.0f) lo = std::min(lo, c), hi = c + 1;
    }
    if (lo >= hi) lo = hi = 0;  // an all-zero row
    col_lo_.push_back(lo);
    col_hi_.push_back(hi);
    block_lo_.push_back(lo / 8 * 8);
    block_hi_.push_back((hi + 7) / 8 * 8);
  }
  if (radius_ > kSerialRadius) {
    patch8_.assign(static_cast<std::size_t>(side) * pitch_, 0);
    patch16_.assign(static_cast<std::size_t>(side) * pitch_, 0);
  }
}

template <>
std::uint8_t* HarmonicPJ::patch<std::uint8_t>() const {
  return patch8_.data();
}
template <>
std::uint16_t* HarmonicPJ::patch<std::uint16_t>() const {
  return patch16_.data();
}

namespace {
template <typename T>
void dense_dot2_scalar(const T* __restrict img, std::ptrdiff_t stride, const float* __restrict kc,
                       const float* __restrict ks, int rows, int pitch, const int* lo, const int* hi, double& c,
                       double& s) {
  double sc = 0.0, ss = 0.0;
  for (int r = 0; r < rows; ++r) {
    const T* p = img + r * stride;
    const float* a = kc + static_cast<std::ptrdiff_t>(r) * pitch;
    const float* b = ks + static_cast<std::ptrdiff_t>(r) * pitch;
    float rc = 0.0f, rs = 0.0f;
    for (int k = lo[r]; k < hi[r]; ++k) rc += a[k] * static_cast<float>(p[k]), rs += b[k] * static_cast<float>(p[k]);
    sc += rc, ss += rs;
  }
  c = sc, s = ss;
}

#if defined(__x86_64__) && defined(__GNUC__)
bool have_avx2() {
  static const bool yes = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return yes;
}

template <typename T>
__attribute__((target("avx2,fma"))) void dense_dot2_avx2(const T* __restrict img, std::ptrdiff_t stride,
                                                         const float* __restrict kc, const float* __restrict ks,
                                                         int rows, int pitch, const int* lo, const int* hi, double& c,
                                                         double& s) {
  __m256d dc = _mm256_setzero_pd(), ds = _mm256_setzero_pd();
  for (int r = 0; r < rows; ++r) {
    const T* p = img + r * stride;
    const float* a = kc + static_cast<std::ptrdiff_t>(r) * pitch;
    const float* b = ks + static_cast<std::ptrdiff_t>(r) * pitch;
    __m256 ac = _mm256_setzero_ps(), as = _mm256_setzero_ps();
    for (int k = lo[r]; k < hi[r]; k += 8) {
      __m256i iv;
      if constexpr (sizeof(T) == 1)
        iv = _mm256_cvtepu8_epi32(_mm_loadl_epi64(reinterpret_cast<const __m128i*>(p + k)));
      else
        iv = _mm256_cvtepu16_epi32(_mm_loadu_si128(reinterpret_cast<const __m128i*>(p + k)));
      const __m256 v = _mm256_cvtepi32_ps(iv);
      ac = _mm256_fmadd_ps(_mm256_loadu_ps(a + k), v, ac);
      as = _mm256_fmadd_ps(_mm256_loadu_ps(b + k), v, as);
    }
    dc = _mm256_add_pd(dc, _mm256_add_pd(_mm256_cvtps_pd(_mm256_castps256_ps128(ac)), _mm256_cvtps_pd(_mm256_extractf128_ps(ac, 1))));
    ds = _mm256_add_pd(ds, _mm256_add_pd(_mm256_cvtps_pd(_mm256_castps256_ps128(as)), _mm256_cvtps_pd(_mm256_extractf128_ps(as, 1))));
  }
  alignas(32) double tc[4], ts[4];
  _mm256_store_pd(tc, dc);
  _mm256_store_pd(ts, ds);
  c = (tc[0] + tc[1]) + (tc[2] + tc[3]);
  s = (ts[0] + ts[1]) + (ts[2] + ts[3]);
}
#endif

// Dense dot products of `rows` image rows with both kernels (the kernel rows are padded with
// zeros to a multiple of 8, so the padding reads are inside the image when the caller checked
// `pitch` columns fit). Each row's float sums are added in double: on busy texture C and S are
// small differences of large sums. Row r reads only the 8-float blocks [lo[r], hi[r]) that hold
// a non-zero tap: a block of zeros would add +0 to every lane (no sum here is ever −0, so that
// changes nothing), and so would an all-zero row to the double sums.
template <typename T>
void dense_dot2(const T* img, std::ptrdiff_t stride, const float* kc, const float* ks, int rows, int pitch, const int* lo,
                const int* hi, double& c, double& s) {
#if defined(__x86_64__) && defined(__GNUC__)
  if (have_avx2()) return dense_dot2_avx2(img, stride, kc, ks, rows, pitch, lo, hi, c, s);
#endif
  dense_dot2_scalar(img, stride, kc, ks, rows, pitch, lo, hi, c, s);
}
}  // namespace

template <typename T>
void HarmonicPJ::components(ImageView<T> img, int cx, int cy, double& c, double& s) const {
  const int r = radius_, side = 2 * r + 1;
  if (cx - r >= 0 && cy - r >= 0 && cx - r + pitch_ <= img.width && cy + r < img.height) {
    dense_dot2(img.row(cy - r) + (cx - r), img.stride, kc_.data(), ks_.data(), side, pitch_, block_lo_.data(),
               block_hi_.data(), c, s);
    return;
  }
  if (r > kSerialRadius) {
    // Near an edge, reads take the nearest edge pixel: the square copied so, row by row (the
    // columns before the image repeat its first pixel, those after its last), then the same
    // vector sums as inside. Each row copies only its blocks with a non-zero tap.
    T* const out = patch<T>();
    const int x0 = cx - r;
    for (int k = 0; k < side; ++k) {
      const T* row = img.row(std::clamp(cy - r + k, 0, img.height - 1));
      T* o = out + static_cast<std::ptrdiff_t>(k) * pitch_;
      const int b0 = block_lo_[static_cast<std::size_t>(k)], b1 = block_hi_[static_cast<std::size_t>(k)];
      const int in0 = std::clamp(-x0, b0, b1), in1 = std::clamp(img.width - x0, in0, b1);  // [in0, in1): inside
      for (int c = b0; c < in0; ++c) o[c] = row[0];
      if (in1 > in0) std::memcpy(o + in0, row + x0 + in0, static_cast<std::size_t>(in1 - in0) * sizeof(T));
      for (int c = in1; c < b1; ++c) o[c] = row[img.width - 1];
    }
    dense_dot2(static_cast<const T*>(out), pitch_, kc_.data(), ks_.data(), side, pitch_, block_lo_.data(), block_hi_.data(), c,
               s);
    return;
  }
  // Near an edge, reads take the nearest edge pixel. One double sum in order, so its time is
  // that of the additions' latency; the columns where both kernels are zero add nothing.
  double sc = 0.0, ss = 0.0;
  for (int dy = -r; dy <= r; ++dy) {
    const T* row = img.row(std::clamp(cy + dy, 0, img.height - 1));
    const auto kr = static_cast<std::size_t>(dy + r);
    for (int dx = col_lo_[kr] - r; dx < col_hi_[kr] - r; ++dx) {
      const std::size_t k = static_cast<std::size_t>(dy + r) * pitch_ + static_cast<std::size_t>(dx + r);
      const double v = row[std::clamp(cx + dx, 0, img.width - 1)];
      sc += kc_[k] * v;
      ss += ks_[k] * v;
    }
  }
  c = sc, s = ss;
}

template void HarmonicPJ::components<std::uint8_t>(Gray8View, int, int, double&, double&) const;
template void HarmonicPJ::components<std::uint16_t>(Gray16View, int, int, double&, double&) const;

AngleEstimate paper_angle(double r0, double r90, double r45, double r135) {
  r0 = std::max(r0, 0.0);
  r90 = std::max(r90, 0.0);
  r45 = std::max(r45, 0.0);
  r135 = std::max(r135, 0.0);
  const auto balance = [](double a, double b) {
    const double hi = std::max(a, b);
    return hi > 0.0 ? std::min(a, b) / hi : -1.0;
  };
  AngleEstimate e;
  if (balance(r0, r90) >= balance(r45, r135)) {
    // 0/90 pair gives |a| in [0, 90]; 45/135 picks a (nearer 45) or 180 − a (nearer 135).
    const double a = std::atan(std::sqrt(r90 / std::max(r0, 1e-300))) * kDeg;
    e.ambiguous = r45 == r135 && a != 0.0 && a != 90.0;
    e.angle_deg = wrap180(r45 >= r135 ? a : 180.0 - a);
  } else {
    // 45/135 pair gives 45 ± b; 0/90 picks the candidate nearer 0 (R0 larger) or 90.
    const double b = std::atan(std::sqrt(r135 / std::max(r45, 1e-300))) * kDeg;
    e.ambiguous = r0 == r90 && b != 0.0 && b != 90.0;
    e.angle_deg = wrap180(r0 >= r90 ? 45.0 - b : 45.0 + b);
  }
  return e;
}

double steerable_angle(double r0, double r90, double r45, double r135) {
  return wrap180(0.5 * std::atan2(r45 - r135, r0 - r90) * kDeg);
}

double harmonic_angle(double c, double s) { return wrap180(0.5 * std::atan2(s, c) * kDeg); }

double two_filter_angle(double r0, double r90) {
  r0 = std::max(r0, 0.0);
  r90 = std::max(r90, 0.0);
  if (r0 == 0.0 && r90 == 0.0) return 0.0;
  return std::atan(std::sqrt(r90 / std::max(r0, 1e-300))) * kDeg;
}

const char* to_string(AngleMethod m) {
  switch (m) {
    case AngleMethod::Paper: return "paper";
    case AngleMethod::Steerable: return "steerable";
    case AngleMethod::Harmonic: return "harmonic";
  }
  return "harmonic";
}

AngleMethod angle_method_from_string(const char* name) {
  if (std::strcmp(name, "paper") == 0) return AngleMethod::Paper;
  if (std::strcmp(name, "steerable") == 0) return AngleMethod::Steerable;
  if (std::strcmp(name, "harmonic") == 0) return AngleMethod::Harmonic;
  throw ConfigError(std::string("angle_method must be 'harmonic' (the filter's second angular harmonic), "
                                "'paper' (4 filters) or 'steerable', got '") + name + "'");
}

}  // namespace holdsite
