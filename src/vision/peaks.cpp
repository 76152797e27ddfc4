#include "holdsite/vision/peaks.hpp"

#include <string>

#include "holdsite/error.hpp"

namespace holdsite {

void PeakList::configure(int S, std::int32_t threshold, std::int64_t min_dist2) {
  if (S < 1 || S > kMaxS)
    throw ConfigError("S (number of holdsites) must be in 1.." + std::to_string(kMaxS) + ", got " +
                      std::to_string(S));
  if (threshold < 1) throw ConfigError("threshold T must be > 0");
  if (min_dist2 < 0) throw ConfigError("D (minimum distance) must be >= 0");
  S_ = S;
  threshold_ = threshold;
  min_dist2_ = min_dist2;
  count_ = 0;
}

static inline std::int64_t dist2(const Peak& p, int x, int y) {
  const std::int64_t dx = p.x - x, dy = p.y - y;
  return dx * dx + dy * dy;
}

std::uint32_t PeakList::offer(std::int32_t m, int x, int y) {
  if (m < threshold_) return 1;
  if (count_ == S_ && m <= peaks_[count_ - 1].magnitude) return 2;
  // Position below every entry at least as strong: ties go to the one scanned first.
  int pos = 0;
  while (pos < count_ && peaks_[pos].magnitude >= m) {
    if (dist2(peaks_[pos], x, y) < min_dist2_) return 3u + 2u * static_cast<std::uint32_t>(pos);
    ++pos;
  }
  std::uint32_t ops = 3u + 2u * static_cast<std::uint32_t>(pos);
  // Remove weaker entries within D of the new one, then insert it at pos.
  int w = pos;
  for (int r = pos; r < count_; ++r) {
    ops += 2;
    if (dist2(peaks_[r], x, y) >= min_dist2_) peaks_[w++] = peaks_[r];
  }
  count_ = w;
  for (int r = count_; r > pos; --r) peaks_[r] = peaks_[r - 1];
  peaks_[pos] = Peak{m, x, y};
  ops += static_cast<std::uint32_t>(count_ - pos) + 1u;
  if (++count_ > S_) count_ = S_;
  return ops;
}

std::uint64_t PeakList::scan_row(const std::int32_t* mrow, const std::uint8_t* mask_row,
                                 const Grid& grid, int row) {
  std::uint64_t ops = 0;
  const int y = grid.y(row);
  // Most cells fail the cheap tests (below T, or not above the weakest of a full list); only the
  // rest pay for the distance checks in offer().
  const auto floor_now = [this] { return count_ == S_ ? peaks_[count_ - 1].magnitude + 1 : threshold_; };
  std::int32_t floor = floor_now();
  const int n = grid.width;
  ops += static_cast<std::uint64_t>(n);
  for (int i = 0; i < n; ++i) {
    const std::int32_t m = mrow[i];
    if (m < floor || (mask_row != nullptr && mask_row[i] != 0)) continue;
    ops += offer(m, grid.x(i), y);
    floor = floor_now();
  }
  return ops;
}

}  // namespace holdsite
