#include "holdsite/vision/pj_filter.hpp"

#include <algorithm>
#include <atomic>
#include <condition_variable>
#include <cstring>
#include <mutex>
#include <string>
#include <thread>
#include <type_traits>

#include "holdsite/error.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define HOLDSITE_X86 1
#endif

namespace holdsite {

namespace {
bool have_avx2_filter() {
#if HOLDSITE_X86
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
#else
  return false;
#endif
}
}  // namespace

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

// One band's integral image: buffer row r holds input rows origin .. origin + r − 1 summed (row
// 0 is zero). Box sums are differences of two of its rows, so each band can start from zero.
// The buffer is a ring of `ring` rows: a row of output reads integral rows at most 2·h + 1
// apart, and the next output row is `stride` rows on, so 2·h + 2 + stride rows stay in cache
// whatever the image height.
struct PJFilter::Work {
  std::uint32_t* I;
  std::uint16_t* I16;  // the 16-bit ring (narrow frames)
  const std::uint32_t* slot;  // slot[r]: where buffer row r starts in the ring (ring_slot_)
  std::uint32_t* row;  // one row's running sum (when not written split directly)
  int origin;           // input row of buffer row 0
  int rows_integrated;  // input rows [origin, rows_integrated) are in the buffer
  std::uint64_t ops;
};

// The pool: band b computes output rows [j0, j1) with its own buffers. Its worker, woken once
// per frame (at the frame's first step), runs through the whole band a block of kBandRows rows at
// a time; a step of the caller computes band 0's next block and then waits until every other
// band has computed its next block too, running any such block itself that its worker has not
// begun (on a loaded machine a worker may wake late: the frame then costs about what one thread
// costs, not a scheduler's time slice more). What a step makes visible does not depend on how far
// the workers ran ahead: step k releases block k of every band, and the operation count is that
// of the released blocks, so the slices and their costs are those of a fixed schedule.
struct PJFilter::Bands {
  struct Band {
    int j0 = 0, j1 = 0;
    int released = 0;               // rows [j0, released) are visible (the caller's side)
    std::atomic<int> computed{0};   // rows [j0, computed) are computed (by whoever held `busy`)
    std::atomic<bool> busy{false};  // held by the thread computing this band's next block
    std::vector<std::uint32_t> I, row;
    std::vector<std::uint16_t> I16;
    int origin = 0, rows_integrated = 0;  // the ring's state: only the holder of `busy` touches it
    std::vector<std::uint64_t> block_ops;  // operations of each block, whoever computed it
    std::uint64_t released_ops = 0;
  };
  std::vector<Band> band;
  std::vector<std::thread> workers;
  std::mutex mu;
  std::condition_variable go;
  std::atomic<std::uint64_t> frame{0};  // bumped by begin(): blocks of an older frame are not begun
  std::uint64_t started = 0;            // the frame the workers were woken for (under mu)
  bool frame_started = false;           // the caller's side: this frame's workers are woken
  bool stop = false;

  static void pause() {
#if HOLDSITE_X86
    _mm_pause();
#endif
  }
  // Takes band b's block lock; spins briefly, then yields (its holder may be descheduled).
  static void lock_band(Band& b) {
    for (int spins = 0; b.busy.exchange(true, std::memory_order_acquire); ++spins)
      if (spins < 256) pause();
      else std::this_thread::yield();
  }
  // The band's next block; the caller holds its lock.
  void run_block(PJFilter& f, Band& b) {
    const int first = b.computed.load(std::memory_order_relaxed);
    Work w{b.I.data(), b.I16.data(), f.ring_slot_.data(), b.row.data(), b.origin, b.rows_integrated, 0};
    const int end = std::min(b.j1, first + kBandRows);
    for (int j = first; j < end; ++j) f.compute_row(w, j);
    b.rows_integrated = w.rows_integrated;
    b.block_ops[static_cast<std::size_t>((first - b.j0) / kBandRows)] = w.ops;
    b.computed.store(end, std::memory_order_release);
  }
  void worker(PJFilter& f, int index) {
    Band& b = band[static_cast<std::size_t>(index)];
    std::uint64_t seen = 0;
    for (;;) {
      {
        std::unique_lock<std::mutex> lock(mu);
        go.wait(lock, [&] { return stop || started != seen; });
        if (stop) return;
        seen = started;
      }
      for (;;) {
        if (frame.load(std::memory_order_acquire) != seen) break;  // begin() moved on
        lock_band(b);
        const bool more = frame.load(std::memory_order_acquire) == seen && b.computed.load(std::memory_order_relaxed) < b.j1;
        if (more) run_block(f, b);
        b.busy.store(false, std::memory_order_release);
        if (!more) break;
      }
    }
  }
};

PJFilter::~PJFilter() {
  if (bands_) {
    {
      std::lock_guard<std::mutex> lock(bands_->mu);
      bands_->stop = true;
      bands_->frame.fetch_add(1, std::memory_order_release);
    }
    bands_->go.notify_all();
    for (std::thread& t : bands_->workers) t.join();
  }
}

int PJFilter::threads() const { return bands_ ? static_cast<int>(bands_->band.size()) : 1; }

bool PJFilter::bands_done() const {
  if (!bands_) return true;
  for (const auto& b : bands_->band)
    if (b.released < b.j1) return false;
  return true;
}

int PJFilter::band_rows_ready() const {
  for (const auto& b : bands_->band)
    if (b.released < b.j1) return b.released;
  return grid_.height;
}

PJFilter::PJFilter(const PJWindow& window, int image_width, int image_height, int stride,
                   std::uint32_t max_value, int threads)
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
  const int ring = std::min(height_ + 1, 2 * window_.margin() + 2 + stride);
  // Eight spare entries per row: the vector loops may read (never use) past a row's end.
  integral_.assign(iw * static_cast<std::size_t>(ring) + 8, 0u);
  // Buffer row r of any band (0 <= r <= height) starts at slot r mod ring: a table, so that the
  // per-row work divides nothing.
  ring_slot_.resize(static_cast<std::size_t>(height_) + 2);
  for (std::size_t r = 0; r < ring_slot_.size(); ++r)
    ring_slot_[r] = static_cast<std::uint32_t>(r % static_cast<std::size_t>(ring) * iw);
  row_.assign(iw + 16, 0u);
  // 8-bit input in 16 bits: the plus band P and the two minus bands O − P each below 2^16, so
  // that their differences of ring entries modulo 2^16 are exact (the whole window's O may wrap:
  // only O − P is used). They are the signed 16-bit operands of the multiply-add: when one may
  // reach 2^15 both go in biased by −2^15 (narrow_bias_), and the constant this takes off the
  // numerator is added back.
  const long long wmax = 255LL * window.W;
  narrow_ok_ = wmax * window.Lp <= 65535 && wmax * 2LL * window.Lm <= 65535 && stride <= 2 && have_avx2_filter();
  narrow_bias_ = narrow_ok_ && !(wmax * window.Lp <= 32767 && wmax * 2LL * window.Lm <= 32767);
  // Thirty-two spare entries: the 16-lane loops read (never use) up to 15 past a row's end.
  if (narrow_ok_) integral16_.assign(iw * static_cast<std::size_t>(ring) + 32, 0u);
  r0_.assign(static_cast<std::size_t>(grid_.size()), 0);
  r90_.assign(static_cast<std::size_t>(grid_.size()), 0);
  mag_.assign(static_cast<std::size_t>(grid_.size()), 0);
  row_max_.assign(static_cast<std::size_t>(grid_.height), 0);
  t0_.assign(static_cast<std::size_t>(grid_.size()), 0);
  t9_.assign(static_cast<std::size_t>(grid_.size()), 0);
  if (threads < 1 || threads > 64) throw ConfigError("threads must be in 1..64, got " + std::to_string(threads));
  threads = std::min(threads, grid_.height);
  if (threads > 1) {
    // Bands of equal row counts; each buffer covers its rows' windows (margin h above and below).
    bands_ = std::make_unique<Bands>();
    bands_->band = std::vector<Bands::Band>(static_cast<std::size_t>(threads));
    const int h = window_.margin();
    for (int b = 0; b < threads; ++b) {
      auto& band = bands_->band[static_cast<std::size_t>(b)];
      band.j0 = static_cast<int>(static_cast<long long>(grid_.height) * b / threads);
      band.j1 = static_cast<int>(static_cast<long long>(grid_.height) * (b + 1) / threads);
      band.origin = grid_.y(band.j0) - h;
      band.I.assign(iw * static_cast<std::size_t>(ring) + 8, 0u);
      if (narrow_ok_) band.I16.assign(iw * static_cast<std::size_t>(ring) + 32, 0u);
      band.row.assign(iw + 16, 0u);
      band.block_ops.assign(static_cast<std::size_t>((band.j1 - band.j0 + kBandRows - 1) / kBandRows), 0u);
      band.released = band.j0;
      band.computed.store(band.j0);
      band.rows_integrated = band.origin;
    }
    for (int b = 1; b < threads; ++b) bands_->workers.emplace_back([this, b] { bands_->worker(*this, b); });
  }
}

void PJFilter::begin(Gray8View image) { start_frame(image.data, nullptr, image.stride); }

void PJFilter::begin(Gray16View image) { start_frame(nullptr, image.data, image.stride); }

void PJFilter::start_frame(const std::uint8_t* src8, const std::uint16_t* src16, std::ptrdiff_t stride) {
  rows_integrated_ = 0;
  next_row_ = 0;
  ops_ = 0;
  if (!bands_) {
    set_source(src8, src16, stride);
    return;
  }
  // A worker may still be in a block of the frame before (abandoned part way): older frames'
  // blocks are no longer begun, and holding each band's lock waits out the one in progress. Only
  // then may the source change: that block still reads the old frame's pixels.
  Bands& p = *bands_;
  p.frame.fetch_add(1, std::memory_order_acq_rel);
  p.frame_started = false;
  for (auto& b : p.band) Bands::lock_band(b);
  set_source(src8, src16, stride);
  for (auto& b : p.band) {
    b.released = b.j0;
    b.computed.store(b.j0, std::memory_order_relaxed);
    b.rows_integrated = b.origin;
    b.released_ops = 0;
    b.busy.store(false, std::memory_order_release);
  }
}

void PJFilter::set_source(const std::uint8_t* src8, const std::uint16_t* src16, std::ptrdiff_t stride) {
  src8_ = src8;
  src16_ = src16;
  src_stride_ = stride;
  narrow_ = narrow_ok_ && src8_ != nullptr;
}

namespace {

#if HOLDSITE_X86
bool have_avx2() {
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
}

// Running sum of eight values plus `carry` (all lanes), which becomes the last lane's sum. The
// carry chain is one addition: the eight's total is broadcast before the carry joins.
__attribute__((target("avx2"), always_inline)) inline __m256i prefix8(__m256i v, __m256i& carry, __m256i last) {
  v = _mm256_add_epi32(v, _mm256_slli_si256(v, 4));
  v = _mm256_add_epi32(v, _mm256_slli_si256(v, 8));
  const __m256i low_total = _mm256_shuffle_epi32(v, 0xFF);
  v = _mm256_add_epi32(v, _mm256_permute2x128_si256(low_total, low_total, 0x08));
  const __m256i total = _mm256_permutevar8x32_epi32(v, last);
  v = _mm256_add_epi32(v, carry);
  carry = _mm256_add_epi32(carry, total);
  return v;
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
    v = prefix8(v, carry, last);
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(run + x + 1), v);
  }
  std::uint32_t r = run[x];
  for (; x < w; ++x) run[x + 1] = r += g[x];
}
#endif


// Stride 2: the integral row (above + this row's running sum) written split, even columns at
// [0, n_even), odd ones after, sixteen pixels at a time. The even columns' sums are the running
// sum of the pixel pairs (2k, 2k + 1) — one prefix of eight 32-bit lanes, with no lane sorted
// — and each odd column's is the even one after it less the pixel between them. The same
// integers as summing pixel by pixel (modulo 2^32), with one prefix in place of two and of the
// two permutes and two lane swaps that sorted them.
template <typename T>
__attribute__((target("avx2"))) void integrate_split_avx2(const T* __restrict g, const std::uint32_t* __restrict above,
                                                         std::uint32_t* __restrict out, int w, int n_even) {
  const std::uint32_t* above_odd = above + n_even;
  std::uint32_t* out_odd = out + n_even;
  out[0] = 0;
  __m256i carry = _mm256_setzero_si256();
  const __m256i last = _mm256_set1_epi32(7), low16 = _mm256_set1_epi32(0xFFFF);
  int x = 0;
  for (; x + 16 <= w; x += 16) {
    // Lane k holds pixels x + 2k (low half) and x + 2k + 1 (high half).
    __m256i v;
    if constexpr (sizeof(T) == 1)
      v = _mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(g + x)));
    else
      v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(g + x));
    const __m256i odd_px = _mm256_srli_epi32(v, 16);
    // Columns x + 2k + 2: the pairs' running sum; columns x + 2k + 1: that less pixel x + 2k + 1.
    const __m256i even = prefix8(_mm256_add_epi32(_mm256_and_si256(v, low16), odd_px), carry, last);
    const __m256i odd = _mm256_sub_epi32(even, odd_px);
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

// R0 and R90 numerators at n centres: 2·Lm·P − Lp·(O − P) = (2·Lm + Lp)·P − Lp·O, with P and O
// the plus-band and whole-window sums. Each is a box sum, four reads of the integral image: rows
// `a` (top) and `b` (bottom) at the box's two end columns, pointers already offset to the first
// centre (consecutive centres are consecutive entries). Unclipped values, clipped values and
// M = R0 + R90.
template <typename E>
struct BoxReads {
  const E *ta, *tb, *ba, *bb;  // top row at the left and right end, bottom row at both
};

HOLDSITE_HOT std::int32_t responses(const BoxReads<std::uint32_t>& ro0, const BoxReads<std::uint32_t>& rp0,
                                   const BoxReads<std::uint32_t>& ro9, const BoxReads<std::uint32_t>& rp9, std::int32_t kp, std::int32_t lp, int n,
                                   std::int32_t* __restrict u0, std::int32_t* __restrict u9, std::int32_t* __restrict mag) {
  const BoxReads<std::uint32_t> o0{ro0.ta, ro0.tb, ro0.ba, ro0.bb}, p0{rp0.ta, rp0.tb, rp0.ba, rp0.bb};
  const BoxReads<std::uint32_t> o9{ro9.ta, ro9.tb, ro9.ba, ro9.bb}, p9{rp9.ta, rp9.tb, rp9.ba, rp9.bb};
  std::int32_t most = 0;
  const auto box = [](const BoxReads<std::uint32_t>& r, int i) {
    return static_cast<std::int32_t>((r.bb[i] - r.tb[i]) - (r.ba[i] - r.ta[i]));
  };
  for (int i = 0; i < n; ++i) {
    const std::int32_t v0 = kp * box(p0, i) - lp * box(o0, i);
    const std::int32_t v9 = kp * box(p9, i) - lp * box(o9, i);
    const std::int32_t c0 = v0 > 0 ? v0 : 0, c9 = v9 > 0 ? v9 : 0;
    u0[i] = v0;
    u9[i] = v9;
    mag[i] = c0 + c9;
    most = most > c0 + c9 ? most : c0 + c9;
  }
  return most;
}

// The 16-bit ring (8-bit input, PJFilter::narrow_ok_). All sums are taken modulo 2^16; a box sum
// of the window is below 2^16, so the differences of four ring entries give it exactly.
#if HOLDSITE_X86
// Running sum of sixteen 8-bit pixels in 16-bit lanes plus `carry` (all lanes), which becomes
// the last lane's sum: shifts within each 128-bit half, then the low half's total into the high.
// The sixteen's total is broadcast before the carry joins, so the chain from one step to the
// next is a single addition.
__attribute__((target("avx2"), always_inline)) inline __m256i prefix16v(__m256i v, __m256i& carry) {
  v = _mm256_add_epi16(v, _mm256_slli_si256(v, 2));
  v = _mm256_add_epi16(v, _mm256_slli_si256(v, 4));
  v = _mm256_add_epi16(v, _mm256_slli_si256(v, 8));
  const __m256i low_total = _mm256_shuffle_epi32(_mm256_shufflehi_epi16(v, 0xFF), 0xFF);
  v = _mm256_add_epi16(v, _mm256_permute2x128_si256(low_total, low_total, 0x08));
  const __m256i total = _mm256_permutevar8x32_epi32(_mm256_shufflehi_epi16(v, 0xFF), _mm256_set1_epi32(7));
  v = _mm256_add_epi16(v, carry);
  carry = _mm256_add_epi16(carry, total);
  return v;
}

__attribute__((target("avx2"), always_inline)) inline __m256i prefix16(const std::uint8_t* g, __m256i& carry) {
  return prefix16v(_mm256_cvtepu8_epi16(_mm_loadu_si128(reinterpret_cast<const __m128i*>(g))), carry);
}

// Integral row = the row above + this row's running sum: natural order (stride 1), sixteen
// pixels a step, or split (stride 2: even columns at [0, n_even), odd ones after), thirty-two:
// the even columns' sums are the running sum of the pixel pairs (2k, 2k + 1), one multiply-add
// of bytes and one prefix of sixteen lanes, and each odd column's is the even one after it less
// the pixel between them, so no lane is sorted. The same integers modulo 2^16 either way.
template <bool Split>
__attribute__((target("avx2"))) void integrate16_avx2(const std::uint8_t* __restrict g, const std::uint16_t* __restrict above,
                                                     std::uint16_t* __restrict out, int w, int n_even) {
  out[0] = 0;
  __m256i carry = _mm256_setzero_si256();
  // Within each 128-bit half: lanes 0, 2, 4, 6 (odd columns x+1, x+3, ...) to the low 8 bytes,
  // lanes 1, 3, 5, 7 (even columns) to the high; then the two halves' odd parts side by side.
  const __m256i sort = _mm256_setr_epi8(0, 1, 4, 5, 8, 9, 12, 13, 2, 3, 6, 7, 10, 11, 14, 15,
                                        0, 1, 4, 5, 8, 9, 12, 13, 2, 3, 6, 7, 10, 11, 14, 15);
  int x = 0;
  if constexpr (Split) {
    const __m256i ones = _mm256_set1_epi8(1);
    for (; x + 32 <= w; x += 32) {
      const __m256i v = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(g + x));
      const __m256i odd_px = _mm256_srli_epi16(v, 8);                      // pixels x + 2k + 1
      const __m256i even = prefix16v(_mm256_maddubs_epi16(v, ones), carry);  // columns x + 2k + 2
      const __m256i odd = _mm256_sub_epi16(even, odd_px);                  // columns x + 2k + 1
      const int k = x / 2;
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + n_even + k),
                          _mm256_add_epi16(odd, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(above + n_even + k))));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + k + 1),
                          _mm256_add_epi16(even, _mm256_loadu_si256(reinterpret_cast<const __m256i*>(above + k + 1))));
    }
  }
  for (; x + 16 <= w; x += 16) {
    const __m256i v = prefix16(g + x, carry);
    if constexpr (Split) {
      const __m256i s = _mm256_permute4x64_epi64(_mm256_shuffle_epi8(v, sort), _MM_SHUFFLE(3, 1, 2, 0));
      const int k = x / 2;
      const __m128i* ao = reinterpret_cast<const __m128i*>(above + n_even + k);
      const __m128i* ae = reinterpret_cast<const __m128i*>(above + k + 1);
      _mm_storeu_si128(reinterpret_cast<__m128i*>(out + n_even + k), _mm_add_epi16(_mm256_castsi256_si128(s), _mm_loadu_si128(ao)));
      _mm_storeu_si128(reinterpret_cast<__m128i*>(out + k + 1), _mm_add_epi16(_mm256_extracti128_si256(s, 1), _mm_loadu_si128(ae)));
    } else {
      const __m256i a = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(above + x + 1));
      _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + x + 1), _mm256_add_epi16(v, a));
    }
  }
  auto r = static_cast<std::uint16_t>(_mm256_extract_epi16(carry, 0));
  for (; x < w; ++x) {
    r = static_cast<std::uint16_t>(r + g[x]);
    const int c = x + 1;
    const int at = Split ? ((c & 1) ? n_even + (c >> 1) : (c >> 1)) : c;
    out[at] = static_cast<std::uint16_t>(above[at] + r);
  }
}

__attribute__((target("avx2"), always_inline)) inline __m256i box16(const BoxReads<std::uint16_t>& r, int i) {
#define HOLDSITE_LOAD16(p) _mm256_loadu_si256(reinterpret_cast<const __m256i*>(p))
  return _mm256_sub_epi16(_mm256_sub_epi16(HOLDSITE_LOAD16(r.bb + i), HOLDSITE_LOAD16(r.tb + i)),
                          _mm256_sub_epi16(HOLDSITE_LOAD16(r.ba + i), HOLDSITE_LOAD16(r.ta + i)));
#undef HOLDSITE_LOAD16
}

// Numerators of 16 centres in order, as two vectors of eight (unpack works within halves).
// Biased: P and O − P (below 2^16, not 2^15) enter as P − 2^15 and O − P − 2^15 (the top bit
// flipped), and `back` = 2^15·(2·Lm − Lp) restores the numerator.
template <bool Bias>
__attribute__((target("avx2"), always_inline)) inline void numerators16(__m256i p, __m256i o, __m256i coef, __m256i back,
                                                                      __m256i& first, __m256i& second) {
  __m256i m = _mm256_sub_epi16(o, p);
  if constexpr (Bias) {
    const __m256i top = _mm256_set1_epi16(static_cast<short>(0x8000));
    p = _mm256_xor_si256(p, top);
    m = _mm256_xor_si256(m, top);
  }
  __m256i lo = _mm256_madd_epi16(_mm256_unpacklo_epi16(p, m), coef);  // centres 0-3, 8-11
  __m256i hi = _mm256_madd_epi16(_mm256_unpackhi_epi16(p, m), coef);  // centres 4-7, 12-15
  if constexpr (Bias) {
    lo = _mm256_add_epi32(lo, back);
    hi = _mm256_add_epi32(hi, back);
  } else {
    (void)back;
  }
  first = _mm256_permute2x128_si256(lo, hi, 0x20);
  second = _mm256_permute2x128_si256(lo, hi, 0x31);
}

// R0 and R90 at n centres, sixteen at a time: box sums in 16-bit lanes, then the numerator as a
// multiply-add of the pairs (P, O − P) with (2·Lm, −Lp), exact in 32 bits. One pass per
// direction, so that the eight row pointers of each stay in registers; the second adds its
// clipped R90 to the clipped R0 of what the first stored. A row of 16 or more centres ends with a
// block that overlaps the one before (it stores the same values again: no pass writes what it
// reads); a shorter row goes through a buffer, because the rows after it may be another
// thread's band.
__attribute__((target("avx2"), always_inline)) inline void put16(std::int32_t* d, __m256i lo, __m256i hi) {
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(d), lo);
  _mm256_storeu_si256(reinterpret_cast<__m256i*>(d + 8), hi);
}

template <bool Bias>
__attribute__((target("avx2"), always_inline)) inline std::int32_t responses16_pass(const BoxReads<std::uint16_t>& o, const BoxReads<std::uint16_t>& p,
                                                             __m256i coef, __m256i back, int n, std::int32_t* __restrict u,
                                                             const std::int32_t* u0, std::int32_t* __restrict mag) {
  const __m256i zero = _mm256_setzero_si256();
  __m256i most = zero;  // M >= 0
  alignas(32) std::int32_t tu[16], tm[16], t0[16];
  const bool short_row = n < 16;
  if (short_row && u0 != nullptr) std::memcpy(t0, u0, static_cast<std::size_t>(n) * sizeof(std::int32_t));
  for (int i = 0; i < n; i += 16) {
    if (i + 16 > n && !short_row) i = n - 16;
    __m256i a, b;
    numerators16<Bias>(box16(p, i), box16(o, i), coef, back, a, b);
    put16(short_row ? tu : u + i, a, b);
    if (u0 != nullptr) {
      const std::int32_t* r0 = short_row ? t0 : u0 + i;
      const __m256i c0a = _mm256_max_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(r0)), zero);
      const __m256i c0b = _mm256_max_epi32(_mm256_loadu_si256(reinterpret_cast<const __m256i*>(r0 + 8)), zero);
      const __m256i ma = _mm256_add_epi32(_mm256_max_epi32(a, zero), c0a), mb = _mm256_add_epi32(_mm256_max_epi32(b, zero), c0b);
      put16(short_row ? tm : mag + i, ma, mb);
      if (!short_row) most = _mm256_max_epi32(most, _mm256_max_epi32(ma, mb));
    }
  }
  if (short_row) {
    const std::size_t bytes = static_cast<std::size_t>(n) * sizeof(std::int32_t);
    std::memcpy(u, tu, bytes);
    if (u0 != nullptr) std::memcpy(mag, tm, bytes);
    std::int32_t m = 0;
    if (u0 != nullptr)
      for (int k = 0; k < n; ++k) m = m > tm[k] ? m : tm[k];
    return m;
  }
  __m128i h = _mm_max_epi32(_mm256_castsi256_si128(most), _mm256_extracti128_si256(most, 1));
  h = _mm_max_epi32(h, _mm_shuffle_epi32(h, _MM_SHUFFLE(1, 0, 3, 2)));
  h = _mm_max_epi32(h, _mm_shuffle_epi32(h, _MM_SHUFFLE(2, 3, 0, 1)));
  return _mm_cvtsi128_si32(h);
}

// The reads come by reference: a struct passed by value is copied by 16-byte loads of the
// caller's 8-byte stores of its pointers, which cannot be forwarded and wait for them (perf: a
// third of compute_row_as's time at 128²).
__attribute__((target("avx2"))) std::int32_t responses16_avx2(const BoxReads<std::uint16_t>& o0, const BoxReads<std::uint16_t>& p0,
                                                     const BoxReads<std::uint16_t>& o9, const BoxReads<std::uint16_t>& p9,
                                                     std::int32_t two_lm, std::int32_t lp, bool bias, int n, std::int32_t* u0,
                                                     std::int32_t* u9, std::int32_t* mag) {
  const __m256i coef = _mm256_set1_epi32(static_cast<std::int32_t>(static_cast<std::uint32_t>(static_cast<std::uint16_t>(-lp)) << 16 |
                                                                   static_cast<std::uint16_t>(two_lm)));
  const __m256i back = _mm256_set1_epi32(32768 * (two_lm - lp));
  if (bias) {
    responses16_pass<true>(o0, p0, coef, back, n, u0, nullptr, nullptr);
    return responses16_pass<true>(o9, p9, coef, back, n, u9, u0, mag);
  }
  responses16_pass<false>(o0, p0, coef, back, n, u0, nullptr, nullptr);
  return responses16_pass<false>(o9, p9, coef, back, n, u9, u0, mag);
}
#endif

// The portable form (unreachable while narrow_ok_ needs AVX2; it keeps compute_row_as generic).
// O may wrap modulo 2^16; P and O − P do not: R = 2·Lm·P − Lp·(O − P).
std::int32_t responses(BoxReads<std::uint16_t> o0, BoxReads<std::uint16_t> p0, BoxReads<std::uint16_t> o9,
                       BoxReads<std::uint16_t> p9, std::int32_t kp, std::int32_t lp, int n, std::int32_t* u0,
                       std::int32_t* u9, std::int32_t* mag) {
  std::int32_t most = 0;
  const std::int32_t two_lm = kp - lp;
  const auto box = [](const BoxReads<std::uint16_t>& r, int i) {
    return static_cast<std::uint16_t>((r.bb[i] - r.tb[i]) - (r.ba[i] - r.ta[i]));
  };
  const auto minus = [](std::uint16_t o, std::uint16_t p) { return static_cast<std::int32_t>(static_cast<std::uint16_t>(o - p)); };
  for (int i = 0; i < n; ++i) {
    const std::uint16_t q0 = box(p0, i), q9 = box(p9, i);
    const std::int32_t v0 = two_lm * q0 - lp * minus(box(o0, i), q0);
    const std::int32_t v9 = two_lm * q9 - lp * minus(box(o9, i), q9);
    const std::int32_t c0 = v0 > 0 ? v0 : 0, c9 = v9 > 0 ? v9 : 0;
    u0[i] = v0, u9[i] = v9, mag[i] = c0 + c9;
    most = most > c0 + c9 ? most : c0 + c9;
  }
  return most;
}

}  // namespace

template <typename T>
void PJFilter::integrate_rows_to(Work& wk, int rows) {
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  const T* src = std::is_same<T, std::uint8_t>::value ? reinterpret_cast<const T*>(src8_)
                                                      : reinterpret_cast<const T*>(src16_);
  std::uint32_t* I = wk.I;
  const int w = width_;
  const bool split = grid_.stride == 2;
  const int n_even = w / 2 + 1, n_odd = (w + 1) / 2;
  if (wk.rows_integrated == wk.origin) std::fill(I, I + iw, 0u);  // the zero row of this frame
  for (int y = wk.rows_integrated; y < rows; ++y) {
    const std::uint32_t* above = I + wk.slot[y - wk.origin];
    std::uint32_t* out = I + wk.slot[y - wk.origin + 1];
#if HOLDSITE_X86
    if (split && have_avx2()) {
      integrate_split_avx2(src + static_cast<std::ptrdiff_t>(y) * src_stride_, above, out, w, n_even);
      continue;
    }
#endif
    running_sum(src + static_cast<std::ptrdiff_t>(y) * src_stride_, wk.row, w);
    if (split)
      add_row_split(above, wk.row, out, n_even, n_odd);
    else
      add_row(above, wk.row, out, static_cast<int>(iw));
  }
  wk.ops += 2ull * static_cast<std::uint64_t>(width_) * static_cast<std::uint64_t>(rows - wk.rows_integrated);
  wk.rows_integrated = rows;
}

void PJFilter::integrate16_to(Work& wk, int rows) {
#if HOLDSITE_X86
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  std::uint16_t* I = wk.I16;
  const int n_even = width_ / 2 + 1;
  if (wk.rows_integrated == wk.origin) std::fill(I, I + iw, static_cast<std::uint16_t>(0));  // the zero row
  for (int y = wk.rows_integrated; y < rows; ++y) {
    const std::uint16_t* above = I + wk.slot[y - wk.origin];
    std::uint16_t* out = I + wk.slot[y - wk.origin + 1];
    const std::uint8_t* g = src8_ + static_cast<std::ptrdiff_t>(y) * src_stride_;
    if (grid_.stride == 2)
      integrate16_avx2<true>(g, above, out, width_, n_even);
    else
      integrate16_avx2<false>(g, above, out, width_, n_even);
  }
#endif
  wk.ops += 2ull * static_cast<std::uint64_t>(width_) * static_cast<std::uint64_t>(rows - wk.rows_integrated);
  wk.rows_integrated = rows;
}

void PJFilter::integrate_until(Work& wk, int rows) {
  if (rows > height_) rows = height_;
  if (rows <= wk.rows_integrated) return;
  if (narrow_)
    integrate16_to(wk, rows);
  else if (src8_ != nullptr)
    integrate_rows_to<std::uint8_t>(wk, rows);
  else
    integrate_rows_to<std::uint16_t>(wk, rows);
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

namespace {
const std::int32_t* clipped(const std::vector<std::int32_t>& from, std::vector<std::int32_t>& to, std::size_t cells) {
  for (std::size_t k = 0; k < cells; ++k) to[k] = from[k] > 0 ? from[k] : 0;
  return to.data();
}
}  // namespace

const std::int32_t* PJFilter::r0() const {
  return clipped(t0_, r0_, static_cast<std::size_t>(rows_ready()) * static_cast<std::size_t>(grid_.width));
}

const std::int32_t* PJFilter::r90() const {
  return clipped(t9_, r90_, static_cast<std::size_t>(rows_ready()) * static_cast<std::size_t>(grid_.width));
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
  if (bands_) {
    Bands& p = *bands_;
    if (!p.frame_started) {
      p.frame_started = true;
      {
        std::lock_guard<std::mutex> lock(p.mu);
        p.started = p.frame.load(std::memory_order_relaxed);
      }
      p.go.notify_all();
    }
    // This step releases the next block of every band: band 0's is the caller's own; any other
    // band's that its worker has not computed yet the caller computes, or waits for the one in
    // progress.
    for (auto& b : p.band) {
      const int target = std::min(b.j1, b.released + kBandRows);
      for (int spins = 0; b.computed.load(std::memory_order_acquire) < target; ++spins) {
        if (!b.busy.exchange(true, std::memory_order_acquire)) {
          if (b.computed.load(std::memory_order_relaxed) < target) p.run_block(*this, b);
          b.busy.store(false, std::memory_order_release);
        } else if (spins < 256) {
          Bands::pause();
        } else {
          std::this_thread::yield();
        }
      }
      if (target > b.released) b.released_ops += b.block_ops[static_cast<std::size_t>((b.released - b.j0) / kBandRows)];
      b.released = target;
    }
    ops_ = 0;
    for (const auto& b : p.band) ops_ += b.released_ops;
    return !done();
  }
  Work w{integral_.data(), integral16_.data(), ring_slot_.data(), row_.data(), 0, rows_integrated_, 0};
  compute_row(w, next_row_);
  rows_integrated_ = w.rows_integrated;
  ops_ += w.ops;
  ++next_row_;
  return !done();
}

void PJFilter::compute_row(Work& wk, int j) {
  if (narrow_)
    compute_row_as<std::uint16_t>(wk, j);
  else
    compute_row_as<std::uint32_t>(wk, j);
}

template <typename E>
void PJFilter::compute_row_as(Work& wk, int j) {
  const int cy = grid_.y(j);
  const int hw = window_.half_width(), hl = window_.half_length(), hp = window_.half_plus();
  integrate_until(wk, cy + window_.margin() + 1);

  // Each band sum is a box sum: four reads of the integral image whatever the window size.
  // R0's boxes span the rows cy ± hw and run along the row; R90's span cy ± hl (whole window)
  // and cy ± hp (plus band) and are W columns wide.
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  const E* I;
  if constexpr (std::is_same<E, std::uint16_t>::value)
    I = wk.I16;
  else
    I = wk.I;
  const auto at = [&](int row) { return I + wk.slot[row - wk.origin]; };
  const E *w_top = at(cy - hw), *w_bot = at(cy + hw + 1);
  const E *o_top = at(cy - hl), *o_bot = at(cy + hl + 1);
  const E *p_top = at(cy - hp), *p_bot = at(cy + hp + 1);

  // Column c of an integral row, for the centres x0 + s·i, i = 0, 1, ...: at stride 2 the row is
  // split (even columns, then odd), so each box end is one contiguous run whatever its parity.
  const int s = grid_.stride, x0 = grid_.x0, n = grid_.width;
  const int n_even = width_ / 2 + 1;
  const auto col = [&](const E* d, int offset) -> const E* {
    const int c = x0 + offset;
    if (s == 2) return d + ((c & 1) ? n_even : 0) + (c >> 1);
    return d + c;
  };
  const auto reads = [&](const E* top, const E* bot, int left, int right) {
    return BoxReads<E>{col(top, left), col(top, right), col(bot, left), col(bot, right)};
  };
  const std::size_t off = static_cast<std::size_t>(j) * static_cast<std::size_t>(n);
  const std::int32_t kp = 2 * window_.Lm + window_.Lp, lp = window_.Lp;
  if (s <= 2) {
    const BoxReads<E> o0 = reads(w_top, w_bot, -hl, hl + 1), p0 = reads(w_top, w_bot, -hp, hp + 1);
    const BoxReads<E> o9 = reads(o_top, o_bot, -hw, hw + 1), p9 = reads(p_top, p_bot, -hw, hw + 1);
#if HOLDSITE_X86
    if constexpr (std::is_same<E, std::uint16_t>::value)
      // narrow_ok_ (the only way here) proved the multiply-add's operands fit 16 bits.
      row_max_[static_cast<std::size_t>(j)] =
          responses16_avx2(o0, p0, o9, p9, 2 * window_.Lm, lp, narrow_bias_, n, t0_.data() + off, t9_.data() + off,
                           mag_.data() + off);
    else
#endif
      row_max_[static_cast<std::size_t>(j)] =
          responses(o0, p0, o9, p9, kp, lp, n, t0_.data() + off, t9_.data() + off, mag_.data() + off);
  } else {
    // Wider strides (rare): one centre at a time.
    std::int32_t most = 0;
    for (int i = 0; i < n; ++i) {
      const int d = s * i;
      const std::int32_t m = responses(reads(w_top, w_bot, d - hl, d + hl + 1), reads(w_top, w_bot, d - hp, d + hp + 1),
                reads(o_top, o_bot, d - hw, d + hw + 1), reads(p_top, p_bot, d - hw, d + hw + 1), kp, lp, 1,
                t0_.data() + off + i, t9_.data() + off + i, mag_.data() + off + i);
      most = most > m ? most : m;
    }
    row_max_[static_cast<std::size_t>(j)] = most;
  }
  wk.ops += 3ull * iw + 14ull * static_cast<std::uint64_t>((n - 1) * s + 1) + 3ull * static_cast<std::uint64_t>(n);
}

}  // namespace holdsite
