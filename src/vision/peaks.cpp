#include "holdsite/vision/peaks.hpp"

#include <limits>
#include <string>

#include "holdsite/error.hpp"

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define HOLDSITE_X86 1
#endif

namespace holdsite {

void PeakList::configure(int S, std::int32_t threshold, std::int64_t min_dist2) {
  if (S < 1 || S > kMaxS)
    throw ConfigError("S (number of holdsites) must be in 1.." + std::to_string(kMaxS) + ", got " +
                      std::to_string(S));
  if (threshold < 1) throw ConfigError("threshold T must be > 0");
  if (min_dist2 < 0) throw ConfigError("D (minimum distance) must be >= 0");
  S_ = S;
  threshold_ = threshold;
  // Squared distances between positions of an image of at most 32767 pixels a side (make_grid)
  // stay below 2^31 − 1, so a larger D² means "every pair is closer than D" and can be capped.
  min_dist2_ = min_dist2 > std::numeric_limits<std::int32_t>::max() ? std::numeric_limits<std::int32_t>::max() : min_dist2;
  count_ = 0;
}

namespace {

// What an offer needs to know about the list against candidate (m, x, y), as bit masks over the
// entries: `stronger` (magnitude >= m), `near` (closer than D). Entries are sorted, so the
// stronger ones are a prefix.
struct Against {
  std::uint64_t stronger = 0, near = 0;
};

inline std::int32_t pack(int x, int y) { return static_cast<std::int32_t>(static_cast<std::uint32_t>(y) << 16 | static_cast<std::uint32_t>(x)); }

inline Against against_scalar(const std::int32_t* mag, const std::int32_t* xy, int n, std::int32_t m, int x, int y,
                              std::int32_t d2min) {
  Against a;
  for (int i = 0; i < n; ++i) {
    const std::int32_t dx = (xy[i] & 0xFFFF) - x, dy = (xy[i] >> 16) - y;
    if (mag[i] >= m) a.stronger |= 1ull << i;
    if (dx * dx + dy * dy < d2min) a.near |= 1ull << i;
  }
  return a;
}

inline std::uint32_t at_least_scalar(const std::int32_t* row, int n, std::int32_t floor) {
  std::uint32_t b = 0;
  for (int k = 0; k < n; ++k) b |= static_cast<std::uint32_t>(row[k] >= floor) << k;
  return b;
}

#if HOLDSITE_X86
bool have_avx2() {
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
}

// Bit k set where row[k] >= floor, k < n <= 32. The last block is loaded under a mask: nothing
// past the row is touched.
__attribute__((target("avx2"), always_inline)) inline std::uint32_t at_least_avx2(const std::int32_t* row, int n,
                                                                                std::int32_t floor) {
  const __m256i f = _mm256_set1_epi32(floor - 1);
  std::uint32_t bits = 0;
  for (int k = 0; k < n; k += 8) {
    const __m256i v = n - k >= 8 ? _mm256_loadu_si256(reinterpret_cast<const __m256i*>(row + k))
                                 : _mm256_maskload_epi32(row + k, _mm256_cmpgt_epi32(_mm256_set1_epi32(n - k), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)));
    bits |= static_cast<std::uint32_t>(_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(v, f)))) << k;
  }
  return n >= 32 ? bits : bits & ((1u << n) - 1u);
}
#endif

}  // namespace

// The paper's insertion rules, given the candidate's masks against the list (and the scan that
// offers candidates), once per instruction set so that the whole scan inlines into one loop.
struct PeakListKernels {
  // Removes the weaker entries within D of the candidate and inserts it; returns the operations
  // counted (those of the paper's walk down the list and of the moves).
  __attribute__((always_inline)) static inline std::uint32_t insert_scalar(PeakList& p, const Against& a, std::int32_t m,
                                                                           std::int32_t xy) {
    const int n = p.count_;
    // Position below every entry at least as strong: ties go to the one scanned first.
    // The stronger entries are a prefix (the list is sorted): their count is the trailing ones.
    const int pos = ~a.stronger == 0 ? 64 : __builtin_ctzll(~a.stronger);
    std::uint32_t ops = 3u + 2u * static_cast<std::uint32_t>(pos) + 2u * static_cast<std::uint32_t>(n - pos);
    // Remove weaker entries within D of the new one, then insert it at pos. Usually one entry
    // goes (the neighbour the candidate outgrew), or none: then a single shift does both.
    int w = n;
    const std::uint64_t drop = a.near & ~a.stronger;
    std::int32_t* mag = p.mag_ + PeakList::kOff;
    std::int32_t* xys = p.xy_ + PeakList::kOff;
    int hi = n;  // entries [pos, hi) move one place up
    if (drop != 0 && (drop & (drop - 1)) == 0) {
      hi = __builtin_ctzll(drop);
      w = n - 1;
    } else if (drop != 0) {
      w = pos;
      for (int r = pos; r < n; ++r)
        if (!((drop >> r) & 1u)) mag[w] = mag[r], xys[w] = xys[r], ++w;
      hi = w;
    }
    for (int r = hi; r > pos; --r) mag[r] = mag[r - 1], xys[r] = xys[r - 1];
    mag[pos] = m, xys[pos] = xy;
    ops += static_cast<std::uint32_t>(w - pos) + 1u;
    p.count_ = w + 1 > p.S_ ? p.S_ : w + 1;
    return ops;
  }

  __attribute__((always_inline)) static inline std::uint32_t apply(PeakList& p, const Against& a, std::int32_t m, std::int32_t xy) {
    // Closer than D to an entry at least as strong: rejected. The cost counted is that of the
    // paper's walk down the list to that entry.
    if (const std::uint64_t block = a.stronger & a.near) return 3u + 2u * static_cast<std::uint32_t>(__builtin_ctzll(block));
    return insert_scalar(p, a, m, xy);
  }

  // The cheap tests first: below T, or (full list) not above its weakest entry.
  __attribute__((always_inline)) static inline bool quick_reject(const PeakList& p, std::int32_t m, std::uint32_t& ops) {
    if (m < p.threshold_) return ops = 1, true;
    if (p.count_ == p.S_ && m <= p.mag_[PeakList::kOff + p.count_ - 1]) return ops = 2, true;
    return false;
  }

  static std::int32_t floor(const PeakList& p) {
    return p.count_ == p.S_ ? p.mag_[PeakList::kOff + p.count_ - 1] + 1 : p.threshold_;
  }

  // Blocks of 32 cells are compared with the floor at once; only cells reaching it are offered.
  // The floor rises as the list fills, which the per-cell test catches; it falls when an
  // insertion removes entries from a full list, and then the block's rest is compared again.
#define HOLDSITE_SCAN_BODY(AT_LEAST, OFFER)                                                           \
  std::uint64_t ops = static_cast<std::uint64_t>(grid.width);                                         \
  const int y = grid.y(row);                                                                          \
  const auto d2min = static_cast<std::int32_t>(p.min_dist2_);                                         \
  std::int32_t fl = floor(p);                                                                         \
  const int n = grid.width;                                                                           \
  for (int base = 0; base < n; base += 32) {                                                          \
    const int len = n - base < 32 ? n - base : 32;                                                    \
    std::int32_t bits_floor = fl;                                                                     \
    std::uint32_t bits = AT_LEAST(mrow + base, len, fl);                                              \
    while (bits) {                                                                                    \
      const int k = __builtin_ctz(bits);                                                              \
      bits &= bits - 1;                                                                               \
      const int i = base + k;                                                                         \
      const std::int32_t m = mrow[i];                                                                 \
      if (m < fl || (mask_row != nullptr && mask_row[i] != 0)) continue;                              \
      ops += OFFER(p, m, grid.x(i), y, d2min);                                                        \
      fl = floor(p);                                                                                  \
      if (fl < bits_floor && k + 1 < len) {                                                           \
        bits = AT_LEAST(mrow + i + 1, len - k - 1, fl) << (k + 1);                                    \
        bits_floor = fl;                                                                              \
      }                                                                                               \
    }                                                                                                 \
  }                                                                                                   \
  return ops;

  __attribute__((always_inline)) static inline std::uint32_t offer_scalar(PeakList& p, std::int32_t m, int x, int y,
                                                                          std::int32_t d2min) {
    const Against a = against_scalar(p.mag_ + PeakList::kOff, p.xy_ + PeakList::kOff, p.count_, m, x, y, d2min);
    return apply(p, a, m, pack(x, y));
  }

  static std::uint64_t scan_scalar(PeakList& p, const std::int32_t* mrow, const std::uint8_t* mask_row, const Grid& grid,
                                   int row) {
    HOLDSITE_SCAN_BODY(at_least_scalar, offer_scalar)
  }

#if HOLDSITE_X86
  // The masks eight entries at a time: "at least as strong" by a compare, "closer than D" by one
  // 16-bit subtraction of the packed positions and one multiply-add (dx² + dy², exact in 32 bits).
  // Then, unless rejected, the insertion as whole-vector blends: lanes (pos, hi] take the entry
  // below, lane pos the candidate, from the top block down so that each block reads its lower
  // neighbour before that is written. No loop here depends on the data but the rare removal of
  // two or more entries at once, which goes the scalar way.
  // Blocks > 0: the list's blocks of eight entries, known when compiled (S up to 8 or 16, the
  // defaults among them: the loops over blocks unroll); 0: (S + 7) / 8 at run time.
  template <int Blocks>
  __attribute__((target("avx2"), always_inline)) static inline std::uint32_t offer_avx2(PeakList& p, std::int32_t m, int x,
                                                                                       int y, std::int32_t d2min) {
    std::int32_t* mag = p.mag_ + PeakList::kOff;
    std::int32_t* xys = p.xy_ + PeakList::kOff;
    const std::int32_t xy = pack(x, y);
    const int n = p.count_;
    const int blocks = Blocks > 0 ? Blocks : (p.S_ + 7) >> 3;  // entries live in [0, S)
    const __m256i vm = _mm256_set1_epi32(m - 1), vd = _mm256_set1_epi32(d2min), vxy = _mm256_set1_epi32(xy);
    Against a;
    for (int b = 0; b < blocks; ++b) {
      const __m256i d = _mm256_sub_epi16(_mm256_load_si256(reinterpret_cast<const __m256i*>(xys + 8 * b)), vxy);
      const __m256i d2 = _mm256_madd_epi16(d, d);
      const __m256i ge = _mm256_cmpgt_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(mag + 8 * b)), vm);
      a.stronger |= static_cast<std::uint64_t>(static_cast<std::uint32_t>(_mm256_movemask_ps(_mm256_castsi256_ps(ge)))) << (8 * b);
      a.near |= static_cast<std::uint64_t>(static_cast<std::uint32_t>(_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(vd, d2)))))
                << (8 * b);
    }
    const std::uint64_t valid = n >= 64 ? ~0ull : (1ull << n) - 1;
    a.stronger &= valid;
    a.near &= valid;
    if (const std::uint64_t block = a.stronger & a.near) return 3u + 2u * static_cast<std::uint32_t>(__builtin_ctzll(block));
    const std::uint64_t drop = a.near & ~a.stronger;
    if (drop & (drop - 1)) return insert_scalar(p, a, m, xy);
    const int pos = __builtin_popcountll(a.stronger);
    const int hi = drop ? __builtin_ctzll(drop) : n;  // lanes (pos, hi] take the entry below
    const int w = drop ? n - 1 : n;
    const __m256i vpos = _mm256_set1_epi32(pos), vhi = _mm256_set1_epi32(hi), vmag = _mm256_set1_epi32(m);
    const __m256i lane = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    for (int b = blocks - 1; b >= 0; --b) {
      const __m256i idx = _mm256_add_epi32(lane, _mm256_set1_epi32(8 * b));
      const __m256i shift = _mm256_andnot_si256(_mm256_cmpgt_epi32(idx, vhi), _mm256_cmpgt_epi32(idx, vpos));
      const __m256i at = _mm256_cmpeq_epi32(idx, vpos);
      std::int32_t* pm = mag + 8 * b;
      std::int32_t* px = xys + 8 * b;
      __m256i nm = _mm256_blendv_epi8(_mm256_load_si256(reinterpret_cast<const __m256i*>(pm)),
                                      _mm256_loadu_si256(reinterpret_cast<const __m256i*>(pm - 1)), shift);
      __m256i nx = _mm256_blendv_epi8(_mm256_load_si256(reinterpret_cast<const __m256i*>(px)),
                                      _mm256_loadu_si256(reinterpret_cast<const __m256i*>(px - 1)), shift);
      _mm256_store_si256(reinterpret_cast<__m256i*>(pm), _mm256_blendv_epi8(nm, vmag, at));
      _mm256_store_si256(reinterpret_cast<__m256i*>(px), _mm256_blendv_epi8(nx, vxy, at));
    }
    p.count_ = w + 1 > p.S_ ? p.S_ : w + 1;
    return 3u + 2u * static_cast<std::uint32_t>(n) + static_cast<std::uint32_t>(w - pos) + 1u;
  }

  template <int Blocks>
  __attribute__((target("avx2"))) static std::uint64_t scan_avx2(PeakList& p, const std::int32_t* mrow,
                                                                 const std::uint8_t* mask_row, const Grid& grid, int row) {
    HOLDSITE_SCAN_BODY(at_least_avx2, offer_avx2<Blocks>)
  }
#endif
#undef HOLDSITE_SCAN_BODY
};

std::uint32_t PeakList::offer(std::int32_t m, int x, int y) {
  std::uint32_t ops = 0;
  if (PeakListKernels::quick_reject(*this, m, ops)) return ops;
  return PeakListKernels::offer_scalar(*this, m, x, y, static_cast<std::int32_t>(min_dist2_));
}

std::uint64_t PeakList::scan_row(const std::int32_t* mrow, const std::uint8_t* mask_row, const Grid& grid, int row) {
#if HOLDSITE_X86
  if (have_avx2()) {
    switch ((S_ + 7) >> 3) {
      case 1: return PeakListKernels::scan_avx2<1>(*this, mrow, mask_row, grid, row);
      case 2: return PeakListKernels::scan_avx2<2>(*this, mrow, mask_row, grid, row);
      default: return PeakListKernels::scan_avx2<0>(*this, mrow, mask_row, grid, row);
    }
  }
#endif
  return PeakListKernels::scan_scalar(*this, mrow, mask_row, grid, row);
}

}  // namespace holdsite
