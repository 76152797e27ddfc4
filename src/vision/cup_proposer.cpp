#include "holdsite/vision/cup_proposer.hpp"

#include <algorithm>
#include <cmath>

#include "holdsite/error.hpp"

namespace holdsite {

namespace {
DetectorConfig checked(const DetectorConfig& c) {
  c.validate();
  return c;
}
}  // namespace

CupProposer::CupProposer(const DetectorConfig& config, int width, int height)
    : config_(checked(config)),
      filter_(config_.cup.window, width, height, config_.stride),
      threshold_(config_.cup.threshold_sum()),
      reach_((config_.cup.window.lip - 1) / config_.stride) {
  const Grid& g = filter_.grid();
  // The list keeps max(S, candidates) peaks, as the Detector's clearance rank does: a long crest
  // holds several peaks D apart, all of one region, and the first S regions are what is proposed.
  peaks_.configure(std::max(config_.S, config_.candidates), threshold_, static_cast<std::int64_t>(std::ceil(config_.D * config_.D - 1e-9)));
  row_.assign(static_cast<std::size_t>(g.width), 0);
  mask_.assign(static_cast<std::size_t>(g.size()), 0);
  owner_.assign(static_cast<std::size_t>(g.size()), 0);
  cells_.assign(static_cast<std::size_t>(g.size()), 0);
  out_.assign(static_cast<std::size_t>(config_.S), Holdsite{});
}

bool CupProposer::begin(Gray8View image, FailureMemory* memory) {
  stage_ = Stage::Idle;
  count_ = 0;
  extra_ops_ = 0;
  if (const char* why = frame_error(image, filter_.image_width(), filter_.image_height())) {
    error_ = why;
    return false;
  }
  error_ = "";
  filter_.begin(image);
  memory_ = memory;
  masked_ = memory != nullptr && memory->active_count() > 0;
  if (masked_) extra_ops_ += memory->rasterize(filter_.grid(), mask_.data());
  std::fill(owner_.begin(), owner_.end(), std::int16_t{0});
  extra_ops_ += owner_.size();
  peaks_.clear();
  next_ = 0;
  stage_ = Stage::Filter;
  return true;
}

bool CupProposer::step() {
  switch (stage_) {
    case Stage::Filter: {
      // One output row and its peak scan: a rejected patch scores 0, below any threshold (>= 1).
      const int j = filter_.rows_ready();
      filter_.step();
      const Grid& g = filter_.grid();
      const std::int64_t* score = filter_.score() + static_cast<std::ptrdiff_t>(j) * g.width;
      for (int i = 0; i < g.width; ++i) row_[static_cast<std::size_t>(i)] = static_cast<std::int32_t>(std::max<std::int64_t>(score[i], 0));
      const std::size_t off = static_cast<std::size_t>(j) * static_cast<std::size_t>(g.width);
      extra_ops_ += static_cast<std::uint64_t>(g.width) + peaks_.scan_row(row_.data(), masked_ ? mask_.data() + off : nullptr, g, j);
      if (filter_.done()) stage_ = peaks_.size() > 0 ? Stage::Regions : Stage::Done;
      break;
    }
    case Stage::Regions:
      region(next_++);
      if (next_ >= peaks_.size() || count_ >= config_.S) stage_ = Stage::Done;
      break;
    case Stage::Idle:
    case Stage::Done:
      return false;
  }
  if (stage_ == Stage::Done && memory_ != nullptr) memory_->advance();
  return stage_ != Stage::Done;
}

void CupProposer::region(int k) {
  const Peak p = peaks_[k];
  const Grid& g = filter_.grid();
  const int pi = (p.x - g.x0) / g.stride, pj = (p.y - g.y0) / g.stride;
  const int seed = pj * g.width + pi;
  extra_ops_ += 4;
  if (owner_[static_cast<std::size_t>(seed)] != 0) return;  // a region already proposed
  const auto mine = static_cast<std::int16_t>(k + 1);
  const std::int64_t* score = filter_.score();
  // Breadth first over the cells whose lip square overlaps this one's (|di|, |dj| <= R) and whose
  // score reaches T; cells_ keeps every cell reached.
  const int R = reach_;
  int n = 0, head = 0;
  cells_[static_cast<std::size_t>(n++)] = seed;
  owner_[static_cast<std::size_t>(seed)] = mine;
  std::int64_t si = 0, sj = 0;
  while (head < n) {
    const int c = cells_[static_cast<std::size_t>(head++)];
    const int ci = c % g.width, cj = c / g.width;
    si += ci, sj += cj;
    for (int qj = std::max(cj - R, 0); qj <= std::min(cj + R, g.height - 1); ++qj)
      for (int qi = std::max(ci - R, 0); qi <= std::min(ci + R, g.width - 1); ++qi) {
        const int q = qj * g.width + qi;
        if (owner_[static_cast<std::size_t>(q)] != 0 || score[q] < threshold_) continue;
        owner_[static_cast<std::size_t>(q)] = mine;
        cells_[static_cast<std::size_t>(n++)] = q;
      }
  }
  extra_ops_ += static_cast<std::uint64_t>(n) * (4 + 3ull * static_cast<std::uint64_t>((2 * R + 1) * (2 * R + 1)));
  double mi = static_cast<double>(si) / n, mj = static_cast<double>(sj) / n;
  // A region bent round a corner may not hold its centroid: then its cell nearest the centroid
  // (the first in row-major order of equals).
  const int ri = static_cast<int>(std::floor(mi + 0.5)), rj = static_cast<int>(std::floor(mj + 0.5));
  if (owner_[static_cast<std::size_t>(rj * g.width + ri)] != mine) {
    double best = -1;
    int at = seed;
    for (int m = 0; m < n; ++m) {
      const int c = cells_[static_cast<std::size_t>(m)];
      const double di = (c % g.width) - mi, dj = (c / g.width) - mj, d2 = di * di + dj * dj;
      if (best < 0 || d2 < best || (d2 == best && c < at)) best = d2, at = c;
    }
    mi = at % g.width, mj = at / g.width;
    extra_ops_ += 6ull * static_cast<std::uint64_t>(n);
  }
  Holdsite h;
  h.x = p.x, h.y = p.y;
  h.cx = g.x0 + g.stride * mi;
  h.cy = g.y0 + g.stride * mj;
  extra_ops_ += 8 + (memory_ != nullptr ? 3ull * static_cast<std::uint64_t>(memory_->size()) : 0);
  // Where the cup goes, not just the peak, must be clear of the failures: a region's other
  // peaks would aim at the same place again.
  if (memory_ != nullptr && memory_->inhibited(static_cast<int>(std::lround(h.cx)), static_cast<int>(std::lround(h.cy)))) return;
  const int b = config_.cup.window.block();
  h.magnitude = static_cast<double>(p.magnitude) / (b * b);
  h.rank = count_ + 1;
  out_[static_cast<std::size_t>(count_++)] = h;
}

}  // namespace holdsite
