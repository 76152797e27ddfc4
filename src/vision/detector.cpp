#include "holdsite/vision/detector.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <string>
#include <thread>
#include <type_traits>

#include "holdsite/error.hpp"
#include "holdsite/units.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#endif

namespace holdsite {

namespace {
int list_capacity(const DetectorConfig& c) { return c.rank == Rank::Clearance ? std::max(c.S, c.candidates) : c.S; }

// Automatic: below a megapixel a frame takes well under a millisecond on one core and handing
// rows to a second thread costs more than it saves (and the executive wants one core anyway).
int filter_threads(const DetectorConfig& c, int width, int height) {
  if (c.threads > 0) return c.threads;
  if (static_cast<long long>(width) * height < 1024LL * 1024LL) return 1;
  return std::thread::hardware_concurrency() >= 2 ? 2 : 1;
}
}  // namespace

namespace {
// Sample positions of one band dimension: n evenly spaced from lo to hi inclusive (the integer
// positions lo..hi themselves when n = hi − lo + 1), n capped so the cost is flat in the window:
// at most 9 along the closing direction (where the bands' edges are) and 5 across it (along the
// part, which the bands only average: for W = 9 the points −4, −2, 0, 2, 4).
constexpr int kMaxAlong = 9, kMaxAcross = 5;
inline int band_samples(int length, int cap = kMaxAlong) { return std::min(length, cap); }
inline double band_pos(int lo, int hi, int n, int k) { return n > 1 ? lo + (hi - lo) * static_cast<double>(k) / (n - 1) : 0.5 * (lo + hi); }
}  // namespace

static DetectorConfig validated(const DetectorConfig& c) {
  c.validate();
  return c;
}

Detector::Detector(const DetectorConfig& config, int image_width, int image_height, std::uint32_t max_value)
    : config_(validated(config)),
      filter_(config.window, image_width, image_height, config.stride, max_value,
              filter_threads(validated(config), image_width, image_height)),
      rot45_(config.window, 45.0),
      rot135_(config.window, 135.0),
      harmonic_(config.window) {
  // Thresholds move to numerator units once, here, so the scan compares integers only. T is in
  // the input's physical unit: gray levels for 8-bit, mm for 16-bit depth (unit_ mm a count).
  unit_ = max_value > 255u ? config_.depth_mm_per_count : 1.0;
  depth_ = max_value > 255u;
  const double t = std::ceil(config_.T / unit_ * static_cast<double>(config_.window.denominator()) - 1e-9);
  const double tmax = static_cast<double>(std::numeric_limits<std::int32_t>::max());
  const auto t_num = static_cast<std::int32_t>(t < 1.0 ? 1.0 : (t > tmax ? tmax : t));
  const auto d2 = static_cast<std::int64_t>(std::ceil(config_.D * config_.D - 1e-9));
  peaks_.configure(list_capacity(config_), t_num, d2 < 0 ? 0 : d2);
  mask_.assign(static_cast<std::size_t>(filter_.grid().size()), 0);
  holdsites_.assign(static_cast<std::size_t>(list_capacity(config_)), Holdsite{});
  dirs_.assign(holdsites_.size(), Direction{});
  // The bands' sample positions (Q16), once: see bands().
  const PJWindow& w = config_.window;
  const int hl = w.Lm + (w.Lp - 1) / 2, hw = (w.W - 1) / 2, hp = (w.Lp - 1) / 2;
  const auto fill = [](std::vector<std::int64_t>& out, int lo, int hi, int length, int cap = kMaxAlong) {
    const int n = band_samples(length, cap);
    for (int k = 0; k < n; ++k) out.push_back(std::llround(band_pos(lo, hi, n, k) * 65536.0));
  };
  fill(band_v_, -hw, hw, w.W, kMaxAcross);
  fill(band_p_, -hp, hp, w.Lp);
  fill(band_m_, hp + 1, hl, w.Lm);
  // A sample at (u, v) lies sqrt(u² + v²) <= sqrt(hl² + hw²) from the centre whatever the angle;
  // one more for the centre's fraction and the bilinear neighbour.
  band_reach_ = static_cast<int>(std::ceil(std::sqrt(static_cast<double>(hl) * hl + static_cast<double>(hw) * hw))) + 1;
  const auto lane = [this](double u, int band) {
    lanes_u_.push_back(static_cast<float>(u));
    lanes_wp_.push_back(band == 0 ? 1.0f : 0.0f);
    lanes_wn_.push_back(band == 1 ? 1.0f : 0.0f);
    lanes_wq_.push_back(band == 2 ? 1.0f : 0.0f);
  };
  for (const std::int64_t u : band_p_) lane(static_cast<double>(u) / 65536.0, 0);
  for (const std::int64_t u : band_m_) lane(-static_cast<double>(u) / 65536.0, 1), lane(static_cast<double>(u) / 65536.0, 2);
  while (lanes_u_.size() % 8 != 0) lane(0.0, -1);
  for (const std::int64_t v : band_v_) lanes_v_.push_back(static_cast<float>(static_cast<double>(v) / 65536.0));
}

template <typename T>
bool Detector::begin_impl(ImageView<T> image, FailureMemory* memory) {
  stage_ = Stage::Idle;
  count_ = 0;
  extra_ops_ = 0;
  slices_ = 0;
  if (const char* why = frame_error(image, filter_.image_width(), filter_.image_height())) {
    error_ = why;
    return false;
  }
  error_ = "";
  filter_.begin(image);
  memory_ = memory;
  masked_ = memory != nullptr && memory->active_count() > 0;
  if (masked_) extra_ops_ += memory->rasterize(filter_.grid(), mask_.data());
  peaks_.clear();
  next_ = 0;
  stage_ = Stage::Filter;
  return true;
}

bool Detector::begin(Gray8View image, FailureMemory* memory) {
  img8_ = image;
  img16_ = Gray16View{};
  return begin_impl(image, memory);
}

bool Detector::begin(Gray16View image, FailureMemory* memory) {
  img16_ = image;
  img8_ = Gray8View{};
  return begin_impl(image, memory);
}

bool Detector::step() {
  // One bounded unit of work per call: an output row (and its peak scan), one candidate's angle
  // and bands, or (rank = clearance) one holdsite's refined centre. The ranking sort (n <= 64)
  // rides with the last candidate.
  switch (stage_) {
    case Stage::Filter: {
      // One row, or with filter threads one block of rows in every band; then the peak scan of
      // the rows ready in scan order (at most a block per slice).
      if (!filter_.done()) filter_.step();
      const Grid& g = filter_.grid();
      const int ready = filter_.rows_ready();
      for (int budget = PJFilter::kBandRows; next_ < ready && budget > 0; --budget, ++next_) {
        const std::size_t off = static_cast<std::size_t>(next_) * static_cast<std::size_t>(g.width);
        extra_ops_ += peaks_.scan_row(filter_.magnitude() + off, masked_ ? mask_.data() + off : nullptr, g, next_,
                                      filter_.row_max()[next_]);
      }
      ++slices_;
      if (next_ >= g.height) stage_ = Stage::Angles, next_ = 0;
      return true;
    }
    case Stage::Angles:
    case Stage::Refine:
      if (img8_.data != nullptr)
        late_step(img8_);
      else
        late_step(img16_);
      ++slices_;
      if (stage_ == Stage::Done && memory_ != nullptr) memory_->advance();
      return stage_ != Stage::Done;
    case Stage::Idle:
    case Stage::Done:
      return false;
  }
  return false;
}

template <typename T>
Holdsite Detector::estimate(ImageView<T> image, int x, int y, bool all, int cell) const {
  const double scale = config_.window.scale() * unit_;  // numerator → gray levels or mm
  Holdsite h;
  h.x = x;
  h.cx = x;
  h.y = y;
  h.cy = y;
  h.r0 = (cell >= 0 ? filter_.unclipped_r0()[cell] : filter_.r0_at(x, y)) * scale;
  h.r90 = (cell >= 0 ? filter_.unclipped_r90()[cell] : filter_.r90_at(x, y)) * scale;
  const AngleMethod method = config_.angle_method;
  if (all || method == AngleMethod::Harmonic) {
    double c, s;
    harmonic_.components(image, x, y, c, s);
    h.angle_harmonic = harmonic_angle(c, s);
  }
  if (all || method != AngleMethod::Harmonic) {
    h.r45 = static_cast<double>(rot45_.numerator_q16(image, x, y)) / 65536.0 * scale;
    h.r135 = static_cast<double>(rot135_.numerator_q16(image, x, y)) / 65536.0 * scale;
    const AngleEstimate paper = paper_angle(h.r0, h.r90, h.r45, h.r135);
    h.angle_paper = paper.angle_deg;
    h.angle_steerable = steerable_angle(h.r0, h.r90, h.r45, h.r135);
    if (method == AngleMethod::Paper) h.ambiguous = paper.ambiguous;
  }
  h.angle_deg = method == AngleMethod::Paper ? h.angle_paper
              : method == AngleMethod::Steerable ? h.angle_steerable
                                                 : h.angle_harmonic;
  h.magnitude = (std::max(h.r0, 0.0) + std::max(h.r90, 0.0));
  return h;
}

template <typename T>
Holdsite Detector::measure(ImageView<T> image, int x, int y) const {
  return estimate(image, x, y, true, -1);
}

template Holdsite Detector::measure<std::uint8_t>(Gray8View, int, int) const;
template Holdsite Detector::measure<std::uint16_t>(Gray16View, int, int) const;


namespace {
#if defined(__x86_64__) && defined(__GNUC__)
bool have_avx2() {
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
}

// The 4-byte words at elements idx of T from base, one per lane: what _mm256_i32gather_epi32(base,
// idx, sizeof(T)) loads, by eight scalar loads. Where the microcode mitigates Gather Data Sampling
// (Skylake to Ice Lake servers, the usual cloud machine) a gather of eight costs about 25 cycles
// (measured on the CI-like machine: 12.3-12.8 ns at 2 GHz, against 7-10 ns for the eight loads
// into a vector, holdsite-bench-vision --gathers), and the band sums were a fifth of the 128²
// frame there.
template <typename T>
__attribute__((target("avx2"), always_inline)) inline __m256i load_words(const int* base, __m256i idx) {
  alignas(32) std::int32_t at[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(at), idx);
  const auto* bytes = reinterpret_cast<const unsigned char*>(base);
  std::int32_t w[8];
  for (int k = 0; k < 8; ++k) std::memcpy(&w[k], bytes + static_cast<std::ptrdiff_t>(at[k]) * static_cast<std::ptrdiff_t>(sizeof(T)), 4);
  return _mm256_setr_epi32(w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7]);
}

// One pixel per lane at element index idx, reading 4-byte words that end at the pixel (or start
// at the image's first byte), so nothing outside the image is touched.
template <typename T>
__attribute__((target("avx2"), always_inline)) inline __m256i gather_pixel(const int* base, __m256i idx) {
  constexpr int back = 4 / static_cast<int>(sizeof(T)) - 1;  // elements before the pixel in its word
  const __m256i start = _mm256_max_epi32(_mm256_sub_epi32(idx, _mm256_set1_epi32(back)), _mm256_setzero_si256());
  const __m256i shift = _mm256_mullo_epi32(_mm256_sub_epi32(idx, start), _mm256_set1_epi32(8 * sizeof(T)));
  const __m256i word = load_words<T>(base, start);
  return _mm256_and_si256(_mm256_srlv_epi32(word, shift), _mm256_set1_epi32(sizeof(T) == 1 ? 0xFF : 0xFFFF));
}

// The band sums eight samples at a time: positions relative to the centre in float (small
// numbers, so 24 bits are ample), bilinear weights in float, and per-lane band weights (1 or 0)
// to add each sample to its band. Inside (Clamp false; the caller checked every read and the
// gathers' 4-byte words lie in the image) two gathers fetch two neighbouring pixels each; near an
// edge each of the four pixels is gathered at its clamped position, as read_q16<true> reads.
template <bool Clamp, typename T>
__attribute__((target("avx2,fma"))) void band_sums_avx2(const T* img, std::ptrdiff_t stride, int width, int height,
                                                       int icx, int icy, float fcx,
                                                       float fcy, float c, float s, const std::vector<float>& vs,
                                                       const std::vector<float>& us, const std::vector<float>& wp,
                                                       const std::vector<float>& wn, const std::vector<float>& wq,
                                                       double out[3]) {
  __m256 a0 = _mm256_setzero_ps(), a1 = a0, a2 = a0;
  const __m256 vc = _mm256_set1_ps(c), vs_ = _mm256_set1_ps(s);
  const __m256i vicx = _mm256_set1_epi32(icx), vicy = _mm256_set1_epi32(icy);
  const __m256i vstride = _mm256_set1_epi32(static_cast<int>(stride));
  const __m256i low = _mm256_set1_epi32(sizeof(T) == 1 ? 0xFF : 0xFFFF);
  const int* base = reinterpret_cast<const int*>(img);
  const int n = static_cast<int>(us.size());
  for (const float v : vs) {
    const __m256 bx = _mm256_set1_ps(fcx - v * s), by = _mm256_set1_ps(fcy + v * c);
    for (int k = 0; k < n; k += 8) {
      const __m256 u = _mm256_loadu_ps(us.data() + k);
      const __m256 dx = _mm256_fmadd_ps(u, vc, bx), dy = _mm256_fmadd_ps(u, vs_, by);
      const __m256 flx = _mm256_floor_ps(dx), fly = _mm256_floor_ps(dy);
      const __m256 fx = _mm256_sub_ps(dx, flx), fy = _mm256_sub_ps(dy, fly);
      const __m256i ix = _mm256_add_epi32(_mm256_cvtps_epi32(flx), vicx);
      const __m256i iy = _mm256_add_epi32(_mm256_cvtps_epi32(fly), vicy);
      __m256 pa, pb, pe, pf;
      if constexpr (Clamp) {
        const __m256i zero = _mm256_setzero_si256(), one = _mm256_set1_epi32(1);
        const __m256i xmax = _mm256_set1_epi32(width - 1), ymax = _mm256_set1_epi32(height - 1);
        const __m256i x0 = _mm256_min_epi32(_mm256_max_epi32(ix, zero), xmax);
        const __m256i x1 = _mm256_min_epi32(_mm256_max_epi32(_mm256_add_epi32(ix, one), zero), xmax);
        const __m256i r0 = _mm256_mullo_epi32(_mm256_min_epi32(_mm256_max_epi32(iy, zero), ymax), vstride);
        const __m256i r1 = _mm256_mullo_epi32(_mm256_min_epi32(_mm256_max_epi32(_mm256_add_epi32(iy, one), zero), ymax), vstride);
        pa = _mm256_cvtepi32_ps(gather_pixel<T>(base, _mm256_add_epi32(r0, x0)));
        pb = _mm256_cvtepi32_ps(gather_pixel<T>(base, _mm256_add_epi32(r0, x1)));
        pe = _mm256_cvtepi32_ps(gather_pixel<T>(base, _mm256_add_epi32(r1, x0)));
        pf = _mm256_cvtepi32_ps(gather_pixel<T>(base, _mm256_add_epi32(r1, x1)));
      } else {
        const __m256i idx = _mm256_add_epi32(_mm256_mullo_epi32(iy, vstride), ix);
        const __m256i g0 = load_words<T>(base, idx);
        const __m256i g1 = load_words<T>(base, _mm256_add_epi32(idx, vstride));
        pa = _mm256_cvtepi32_ps(_mm256_and_si256(g0, low));
        pb = _mm256_cvtepi32_ps(_mm256_and_si256(_mm256_srli_epi32(g0, 8 * sizeof(T)), low));
        pe = _mm256_cvtepi32_ps(_mm256_and_si256(g1, low));
        pf = _mm256_cvtepi32_ps(_mm256_and_si256(_mm256_srli_epi32(g1, 8 * sizeof(T)), low));
      }
      const __m256 top = _mm256_fmadd_ps(_mm256_sub_ps(pb, pa), fx, pa);
      const __m256 bot = _mm256_fmadd_ps(_mm256_sub_ps(pf, pe), fx, pe);
      const __m256 val = _mm256_fmadd_ps(_mm256_sub_ps(bot, top), fy, top);
      a0 = _mm256_fmadd_ps(val, _mm256_loadu_ps(wp.data() + k), a0);
      a1 = _mm256_fmadd_ps(val, _mm256_loadu_ps(wn.data() + k), a1);
      a2 = _mm256_fmadd_ps(val, _mm256_loadu_ps(wq.data() + k), a2);
    }
  }
  alignas(32) float t[3][8];
  _mm256_store_ps(t[0], a0);
  _mm256_store_ps(t[1], a1);
  _mm256_store_ps(t[2], a2);
  // Lane by lane in double, the three sums side by side: three short dependency chains at once.
  double s0 = 0.0, s1 = 0.0, s2 = 0.0;
  for (int j = 0; j < 8; ++j) s0 += t[0][j], s1 += t[1][j], s2 += t[2][j];
  out[0] = s0, out[1] = s1, out[2] = s2;
}
#endif

// Q32 bilinear value at Q16 position (x, y); Clamp: reads beyond the image take the edge pixel.
template <bool Clamp, typename T>
inline std::int64_t read_q16(ImageView<T> image, std::int64_t x, std::int64_t y) {
  int ix = static_cast<int>(x >> 16), iy = static_cast<int>(y >> 16);  // floor (arithmetic shift)
  const std::int64_t fx = x & 0xFFFF, fy = y & 0xFFFF;
  std::int64_t a, b, e, f;
  if constexpr (Clamp) {
    const int xmax = image.width - 1, ymax = image.height - 1;
    const auto px = [&](int xx, int yy) { return static_cast<std::int64_t>(image.at(std::clamp(xx, 0, xmax), std::clamp(yy, 0, ymax))); };
    a = px(ix, iy), b = px(ix + 1, iy), e = px(ix, iy + 1), f = px(ix + 1, iy + 1);
  } else {
    const T* r0 = image.row(iy) + ix;
    const T* r1 = image.row(iy + 1) + ix;
    a = r0[0], b = r0[1], e = r1[0], f = r1[1];
  }
  const std::int64_t top = (a << 16) + (b - a) * fx, bot = (e << 16) + (f - e) * fx;
  return (top << 16) + (bot - top) * fy;
}

template <bool Clamp, typename T>
void band_sums_impl(ImageView<T> image, std::int64_t cx, std::int64_t cy, std::int64_t cq, std::int64_t sq,
                    const std::vector<std::int64_t>& vs, const std::vector<std::int64_t>& ps,
                    const std::vector<std::int64_t>& ms, std::int64_t sums[3]) {
  for (const std::int64_t v : vs) {
    const std::int64_t bx = cx - ((v * sq) >> 16), by = cy + ((v * cq) >> 16);
    for (const std::int64_t u : ps) sums[0] += read_q16<Clamp>(image, bx + ((u * cq) >> 16), by + ((u * sq) >> 16));
    for (const std::int64_t u : ms) {
      const std::int64_t dx = (u * cq) >> 16, dy = (u * sq) >> 16;
      sums[1] += read_q16<Clamp>(image, bx - dx, by - dy);
      sums[2] += read_q16<Clamp>(image, bx + dx, by + dy);
    }
  }
}
}  // namespace

template <typename T>
void Detector::band_sums(ImageView<T> image, std::int64_t cx, std::int64_t cy, std::int64_t cq, std::int64_t sq,
                         double out[3]) const {
  // Bilinear reads over the rotated window centred at Q16 (cx, cy), clamped at the edges, as
  // reference.jaw_bands, in Q16 fixed point: positions, weights and sums are integers (no libm).
  // The angle is arbitrary, so no tap table. Each band is sampled on at most 9 × 5 points (along ×
  // across the closing direction), so the cost does not grow with the window.
  // out: means of the plus band, the u < 0 band and the u > 0 band, gray levels.
  const int reach = band_reach_ + 1;
  const int ix0 = static_cast<int>(cx >> 16), iy0 = static_cast<int>(cy >> 16);
  const bool inside = ix0 >= reach && iy0 >= reach && ix0 + reach < image.width && iy0 + reach < image.height;
  const double nv = static_cast<double>(band_v_.size());
#if defined(__x86_64__) && defined(__GNUC__)
  // Two more columns on the right: the gathers read a 4-byte word from the sample's left pixel.
  if (have_avx2()) {
    double sums[3];
    const float fx = static_cast<float>((cx & 0xFFFF) / 65536.0), fy = static_cast<float>((cy & 0xFFFF) / 65536.0);
    const float c = static_cast<float>(cq / 65536.0), s = static_cast<float>(sq / 65536.0);
    if (inside && ix0 + reach + 3 < image.width)
      band_sums_avx2<false>(image.data, image.stride, image.width, image.height, ix0, iy0, fx, fy, c, s, lanes_v_, lanes_u_,
                            lanes_wp_, lanes_wn_, lanes_wq_, sums);
    else
      band_sums_avx2<true>(image.data, image.stride, image.width, image.height, ix0, iy0, fx, fy, c, s, lanes_v_, lanes_u_,
                           lanes_wp_, lanes_wn_, lanes_wq_, sums);
    out[0] = sums[0] / (nv * static_cast<double>(band_p_.size()));
    out[1] = sums[1] / (nv * static_cast<double>(band_m_.size()));
    out[2] = sums[2] / (nv * static_cast<double>(band_m_.size()));
    return;
  }
#endif
  std::int64_t sums[3] = {0, 0, 0};  // Q32 (9·9 reads of 65535 fit easily)
  if (inside)
    band_sums_impl<false>(image, cx, cy, cq, sq, band_v_, band_p_, band_m_, sums);
  else
    band_sums_impl<true>(image, cx, cy, cq, sq, band_v_, band_p_, band_m_, sums);
  constexpr double kQ32 = 1.0 / 4294967296.0;
  out[0] = static_cast<double>(sums[0]) * kQ32 / (nv * static_cast<double>(band_p_.size()));
  out[1] = static_cast<double>(sums[1]) * kQ32 / (nv * static_cast<double>(band_m_.size()));
  out[2] = static_cast<double>(sums[2]) * kQ32 / (nv * static_cast<double>(band_m_.size()));
}

void Detector::set_footprint(const FingerFootprint& f) {
  const bool off = f.thickness == 0.0 && f.width == 0.0;  // a default-constructed footprint
  if (!off) {
    const auto bad = [](double v, double lo) { return !std::isfinite(v) || v < lo || v > 1000.0; };
    if (bad(f.inner, 0.0)) throw ConfigError("finger footprint: inner (centre to a finger's inner face) must be 0..1000 px, got " + std::to_string(f.inner));
    if (bad(f.thickness, 1e-6) || bad(f.width, 1e-6))
      throw ConfigError("finger footprint: thickness and width must be > 0 and at most 1000 px, got " + std::to_string(f.thickness) + " and " +
                        std::to_string(f.width));
    if (bad(f.insertion, 0.0)) throw ConfigError("finger footprint: insertion must be 0..1000 mm, got " + std::to_string(f.insertion));
    if (depth_ && f.falloff != 0.0)
      throw ConfigError("finger footprint: falloff (the intensity model's c_w) must be 0 on a 16-bit height image, got " + std::to_string(f.falloff));
    if (!depth_ && bad(f.falloff, 1e-6))
      throw ConfigError("finger footprint: on 8-bit intensity the falloff (the image model's c_w, mm) must be > 0, got " + std::to_string(f.falloff));
  }
  if (off || !config_.footprint_check) {
    footprint_ = FingerFootprint{}, foot_nu_ = foot_nv_ = 0, foot_insertion_q32_ = foot_ratio_q16_ = 0;
    return;
  }
  footprint_ = f;
  // Samples at most a pixel apart from edge to edge (both included), so no pixel of a footprint
  // is stepped over; at most kMaxFootprint each way (a finger 15 px across is sampled every ~1.07 px).
  const auto fill = [](std::array<std::int64_t, kMaxFootprint>& out, double lo, double hi) {
    const int n = std::clamp(static_cast<int>(std::ceil(hi - lo - 1e-9)) + 1, 1, kMaxFootprint);
    for (int k = 0; k < n; ++k) out[static_cast<std::size_t>(k)] = std::llround((n > 1 ? lo + (hi - lo) * k / (n - 1) : 0.5 * (lo + hi)) * 65536.0);
    return n;
  };
  foot_nu_ = fill(foot_u_, f.inner, f.inner + f.thickness);
  foot_nv_ = fill(foot_v_, -0.5 * f.width, 0.5 * f.width);
  const double depth_mm = f.insertion + config_.footprint_margin;
  foot_insertion_q32_ = depth_ ? std::llround(depth_mm / unit_ * 4294967296.0) : 0;
  foot_ratio_q16_ = depth_ ? 0 : std::llround(std::min(1.0, std::exp(-3.0 * depth_mm / f.falloff)) * 65536.0);
}

Detector::Direction Detector::direction(double deg) {
  const double t = deg_to_rad(deg);
  Direction d;
  d.c = std::cos(t), d.s = std::sin(t);
  d.cq = std::llround(d.c * 65536.0), d.sq = std::llround(d.s * 65536.0);
  return d;
}

template <typename T>
void Detector::bands(ImageView<T> image, Holdsite& h, const Direction& a) const {
  double m[3];
  band_sums(image, static_cast<std::int64_t>(h.x) << 16, static_cast<std::int64_t>(h.y) << 16, a.cq, a.sq, m);
  h.plus = m[0], h.jaw_neg = m[1], h.jaw_pos = m[2];
  h.clearance = h.plus > 0 ? 1.0 - std::max(h.jaw_neg, h.jaw_pos) / h.plus : -1.0;
}

template <typename T>
void Detector::fingers(ImageView<T> image, Holdsite& h, const Direction& a) const {
  // The highest sample of either footprint against the fingertips' depth, in Q32 counts: integer
  // reads and one integer comparison, as the bands'. The level is the surface the proximity beam
  // (from the palm's middle) stops over, the height at the centre.
  const std::int64_t cx = static_cast<std::int64_t>(h.x) << 16, cy = static_cast<std::int64_t>(h.y) << 16;
  const std::int64_t level = read_q16<true>(image, cx, cy);
  std::int64_t highest = std::numeric_limits<std::int64_t>::min();
  for (int j = 0; j < foot_nv_; ++j) {
    const std::int64_t v = foot_v_[static_cast<std::size_t>(j)];
    const std::int64_t bx = cx - ((v * a.sq) >> 16), by = cy + ((v * a.cq) >> 16);
    for (int i = 0; i < foot_nu_; ++i) {
      const std::int64_t u = foot_u_[static_cast<std::size_t>(i)];
      const std::int64_t dx = (u * a.cq) >> 16, dy = (u * a.sq) >> 16;
      highest = std::max({highest, read_q16<true>(image, bx - dx, by - dy), read_q16<true>(image, bx + dx, by + dy)});
    }
  }
  // Height: the fingertips' level is the centre's less the insertion. Intensity: that fraction of
  // the centre's brightness (Q32 × Q16 fits: 255 · 2^32 · 2^16 < 2^63).
  const std::int64_t tips = depth_ ? level - foot_insertion_q32_ : (level >> 16) * foot_ratio_q16_;
  const std::int64_t room = tips - highest;
  h.footprint_checked = true;
  h.finger_room = static_cast<double>(room) / 4294967296.0 * unit_;
  if (room < 0) h.clearance -= 2.0;  // after every clear candidate, in its own order among the blocked
}

template <typename T>
void Detector::refine(ImageView<T> image, Holdsite& h, const Direction& a) const {
  // The grid is sampled every `stride` pixels and the jaws' margin beside a shaft is a few
  // millimetres, so the centre is refined across the part: the PJ response at the estimated
  // angle one pixel either way along the closing direction, and the vertex of the symmetric
  // triangle through the three values (a box part under a box filter gives a triangular peak).
  const auto response = [&](int d) {
    double m[3];
    band_sums(image, (static_cast<std::int64_t>(h.x) << 16) + d * a.cq, (static_cast<std::int64_t>(h.y) << 16) + d * a.sq, a.cq, a.sq, m);
    return m[0] - 0.5 * (m[1] + m[2]);
  };
  const double r0 = h.plus - 0.5 * (h.jaw_neg + h.jaw_pos), rm = response(-1), rp = response(1);
  double d = 0;
  const double drop = r0 - std::min(rm, rp);
  if (r0 >= rm && r0 >= rp && drop > 0) d = std::clamp((rp - rm) / (2 * drop), -1.0, 1.0);
  else if (rp > r0 && rp >= rm) d = 1.0;  // the peak lies beyond a pixel: move at most one
  else if (rm > r0) d = -1.0;
  h.cx = h.x + d * a.c;
  h.cy = h.y + d * a.s;
}

template <typename T>
void Detector::late_step(ImageView<T> image) {
  const int n = peaks_.size();
  if (stage_ == Stage::Angles) {
    if (next_ < n) {
      const int i = next_++;
      const Peak& p = peaks_[i];
      const Grid& g = filter_.grid();
      Holdsite h = estimate(image, p.x, p.y, false, (p.y - g.y0) / g.stride * g.width + (p.x - g.x0) / g.stride);
      h.magnitude = p.magnitude * config_.window.scale() * unit_;  // exactly the value the list was ranked by
      h.rank = i + 1;
      const Direction dir = direction(h.angle_deg);
      bands(image, h, dir);
      if (foot_nu_ > 0 && config_.rank == Rank::Clearance) {  // the paper's list stays the paper's
        fingers(image, h, dir);
        extra_ops_ += 12ull * (2ull * static_cast<std::uint64_t>(foot_nu_) * static_cast<std::uint64_t>(foot_nv_) + 1) + 10;
      }
      holdsites_[static_cast<std::size_t>(i)] = h;
      dirs_[static_cast<std::size_t>(i)] = dir;
      const PJWindow& w = config_.window;
      extra_ops_ += (config_.angle_method == AngleMethod::Harmonic ? harmonic_.ops() : rot45_.ops() + rot135_.ops()) + 40 +
                    12ull * band_samples(w.W, kMaxAcross) * (2 * band_samples(w.Lm) + band_samples(w.Lp));
    }
    if (next_ < n) return;
    count_ = std::min(n, config_.S);
    next_ = 0;
    if (config_.rank != Rank::Clearance) {
      stage_ = Stage::Done;
      return;
    }
    // Stable: equal clearance keeps the paper's order. Insertion sort of indices (n <= 64, no
    // allocation), then the first S holdsites copied into place through a raw buffer.
    auto* hs = holdsites_.data();
    int order[PeakList::kMaxS];
    for (int i = 0; i < n; ++i) {
      int j = i;
      for (; j > 0 && hs[order[j - 1]].clearance < hs[i].clearance; --j) order[j] = order[j - 1];
      order[j] = i;
    }
    static_assert(std::is_trivially_copyable<Holdsite>::value, "holdsites are copied as bytes");
    alignas(Holdsite) unsigned char top[sizeof(Holdsite) * PeakList::kMaxS];
    for (int i = 0; i < count_; ++i) std::memcpy(top + i * sizeof(Holdsite), &hs[order[i]], sizeof(Holdsite));
    std::memcpy(static_cast<void*>(hs), top, sizeof(Holdsite) * static_cast<std::size_t>(count_));
    Direction dirs[PeakList::kMaxS];
    for (int i = 0; i < count_; ++i) dirs[i] = dirs_[static_cast<std::size_t>(order[i])];
    std::copy(dirs, dirs + count_, dirs_.begin());
    extra_ops_ += static_cast<std::uint64_t>(n) * static_cast<std::uint64_t>(n);
    for (int i = 0; i < count_; ++i) hs[i].rank = i + 1;
    stage_ = count_ > 0 ? Stage::Refine : Stage::Done;
    return;
  }
  // Stage::Refine: one holdsite per slice, in rank order.
  refine(image, holdsites_[static_cast<std::size_t>(next_)], dirs_[static_cast<std::size_t>(next_)]);
  extra_ops_ += 2ull * 12ull * band_v_.size() * (2 * band_m_.size() + band_p_.size());
  if (++next_ >= count_) stage_ = Stage::Done;
}

}  // namespace holdsite
