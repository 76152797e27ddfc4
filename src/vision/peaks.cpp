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

// What offer() needs to know about the list against candidate (m, x, y), as bit masks over the
// entries: `stronger` (magnitude >= m), `near` (closer than D). Entries are sorted, so the
// stronger ones are a prefix.
struct Against {
  std::uint64_t stronger = 0, near = 0;
};

Against against_scalar(const std::int32_t* mag, const std::int32_t* xs, const std::int32_t* ys, int n, std::int32_t m,
                       int x, int y, std::int32_t d2min) {
  Against a;
  for (int i = 0; i < n; ++i) {
    const std::int32_t dx = xs[i] - x, dy = ys[i] - y;
    if (mag[i] >= m) a.stronger |= 1ull << i;
    if (dx * dx + dy * dy < d2min) a.near |= 1ull << i;
  }
  return a;
}

#if HOLDSITE_X86
__attribute__((target("avx2"))) Against against_avx2(const std::int32_t* mag, const std::int32_t* xs,
                                                     const std::int32_t* ys, int n, std::int32_t m, int x, int y,
                                                     std::int32_t d2min) {
  Against a;
  const __m256i vx = _mm256_set1_epi32(x), vy = _mm256_set1_epi32(y);
  const __m256i vm = _mm256_set1_epi32(m - 1), vd = _mm256_set1_epi32(d2min);
  for (int i = 0; i < n; i += 8) {
    const __m256i dx = _mm256_sub_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(xs + i)), vx);
    const __m256i dy = _mm256_sub_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(ys + i)), vy);
    const __m256i d2 = _mm256_add_epi32(_mm256_mullo_epi32(dx, dx), _mm256_mullo_epi32(dy, dy));
    const __m256i ge = _mm256_cmpgt_epi32(_mm256_load_si256(reinterpret_cast<const __m256i*>(mag + i)), vm);
    const __m256i nr = _mm256_cmpgt_epi32(vd, d2);
    a.stronger |= static_cast<std::uint64_t>(static_cast<unsigned>(_mm256_movemask_ps(_mm256_castsi256_ps(ge)))) << i;
    a.near |= static_cast<std::uint64_t>(static_cast<unsigned>(_mm256_movemask_ps(_mm256_castsi256_ps(nr)))) << i;
  }
  const std::uint64_t valid = n >= 64 ? ~0ull : (1ull << n) - 1;
  a.stronger &= valid;
  a.near &= valid;
  return a;
}

bool have_avx2() {
  static const bool yes = __builtin_cpu_supports("avx2");
  return yes;
}

// Indices i < n (in order) where row[i] >= floor, as a bit mask per 32 cells.
__attribute__((target("avx2"))) std::uint32_t at_least_avx2(const std::int32_t* row, int n, std::int32_t floor) {
  const __m256i f = _mm256_set1_epi32(floor - 1);
  std::uint32_t bits = 0;
  for (int k = 0; k < 32 && k < n; k += 8) {
    // The last block of a row is loaded under a mask: nothing past the row is touched.
    const __m256i v = n - k >= 8 ? _mm256_loadu_si256(reinterpret_cast<const __m256i*>(row + k))
                                 : _mm256_maskload_epi32(row + k, _mm256_cmpgt_epi32(_mm256_set1_epi32(n - k), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7)));
    bits |= static_cast<std::uint32_t>(_mm256_movemask_ps(_mm256_castsi256_ps(_mm256_cmpgt_epi32(v, f)))) << k;
  }
  return n >= 32 ? bits : bits & ((1u << n) - 1u);
}
#endif

}  // namespace

std::uint32_t PeakList::offer(std::int32_t m, int x, int y) {
  if (m < threshold_) return 1;
  if (count_ == S_ && m <= mag_[count_ - 1]) return 2;
  const int n = count_;
  const auto d2min = static_cast<std::int32_t>(min_dist2_);
#if HOLDSITE_X86
  const Against a = have_avx2() ? against_avx2(mag_, x_, y_, n, m, x, y, d2min) : against_scalar(mag_, x_, y_, n, m, x, y, d2min);
#else
  const Against a = against_scalar(mag_, x_, y_, n, m, x, y, d2min);
#endif
  // Closer than D to an entry at least as strong: rejected. The cost counted is that of the
  // paper's walk down the list to that entry.
  if (const std::uint64_t block = a.stronger & a.near) return 3u + 2u * static_cast<std::uint32_t>(__builtin_ctzll(block));
  // Position below every entry at least as strong: ties go to the one scanned first.
  // The stronger entries are a prefix (the list is sorted): their count is the trailing ones.
  const int pos = ~a.stronger == 0 ? 64 : __builtin_ctzll(~a.stronger);
  std::uint32_t ops = 3u + 2u * static_cast<std::uint32_t>(pos) + 2u * static_cast<std::uint32_t>(n - pos);
  // Remove weaker entries within D of the new one, then insert it at pos. Usually one entry
  // goes (the neighbour the candidate outgrew), or none: then a single shift does both.
  int w = n;
  const std::uint64_t drop = a.near & ~a.stronger;
  const auto shift = [this](int from, int to) {  // entries [from, to) one place up
    for (int r = to; r > from; --r) mag_[r] = mag_[r - 1], x_[r] = x_[r - 1], y_[r] = y_[r - 1];
  };
  if (drop == 0) {
    shift(pos, n);
  } else if ((drop & (drop - 1)) == 0) {
    const int r = __builtin_ctzll(drop);
    shift(pos, r);
    w = n - 1;
  } else {
    w = pos;
    for (int r = pos; r < n; ++r)
      if (!((drop >> r) & 1u)) mag_[w] = mag_[r], x_[w] = x_[r], y_[w] = y_[r], ++w;
    shift(pos, w);
  }
  mag_[pos] = m, x_[pos] = x, y_[pos] = y;
  ops += static_cast<std::uint32_t>(w - pos) + 1u;
  count_ = w + 1 > S_ ? S_ : w + 1;
  return ops;
}

std::uint64_t PeakList::scan_row(const std::int32_t* mrow, const std::uint8_t* mask_row,
                                 const Grid& grid, int row) {
  std::uint64_t ops = 0;
  const int y = grid.y(row);
  // Most cells fail the cheap tests (below T, or not above the weakest of a full list); only the
  // rest pay for the distance checks in offer(). Blocks of 32 cells are compared with the floor
  // at once. The floor rises as the list fills, which the per-cell test catches; it falls when
  // an insertion removes entries from a full list, and then the block's rest is compared again.
  const auto floor_now = [this] { return count_ == S_ ? mag_[count_ - 1] + 1 : threshold_; };
  const auto at_least = [](const std::int32_t* r, int len, std::int32_t f) {
#if HOLDSITE_X86
    if (have_avx2()) return at_least_avx2(r, len, f);
#endif
    std::uint32_t b = 0;
    for (int k = 0; k < len; ++k) b |= static_cast<std::uint32_t>(r[k] >= f) << k;
    return b;
  };
  std::int32_t floor = floor_now();
  const int n = grid.width;
  ops += static_cast<std::uint64_t>(n);
  for (int base = 0; base < n; base += 32) {
    const int len = n - base < 32 ? n - base : 32;
    std::int32_t bits_floor = floor;
    std::uint32_t bits = at_least(mrow + base, len, floor);
    while (bits) {
      const int k = __builtin_ctz(bits);
      bits &= bits - 1;
      const int i = base + k;
      const std::int32_t m = mrow[i];
      if (m < floor || (mask_row != nullptr && mask_row[i] != 0)) continue;
      ops += offer(m, grid.x(i), y);
      floor = floor_now();
      if (floor < bits_floor && k + 1 < len) {
        bits = at_least(mrow + i + 1, len - k - 1, floor) << (k + 1);
        bits_floor = floor;
      }
    }
  }
  return ops;
}

}  // namespace holdsite
