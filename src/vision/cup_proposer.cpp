#include "holdsite/vision/cup_proposer.hpp"

#include <algorithm>
#include <cmath>

#include "holdsite/error.hpp"

namespace holdsite {

namespace {
constexpr int kDirections = 32;
constexpr double kPi = 3.14159265358979323846;
// An edge: a block below kDropNum/kDropDen of the block two pixels back (or above its inverse).
constexpr std::int64_t kDropNum = 7, kDropDen = 10;
constexpr int kLengthSlack = 4;  // pixels a top seen whole may fall short of the part's length

DetectorConfig checked(const DetectorConfig& c) {
  c.validate();
  return c;
}
}  // namespace

CupProposer::CupProposer(const DetectorConfig& config, int width, int height)
    : config_(checked(config)),
      filter_(config_.cup.window, width, height, config_.stride),
      threshold_(config_.cup.threshold_sum()),
      face_threshold_(config_.cup.face_threshold_sum()),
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
  const int b = config_.cup.window.block();
  const double m = config_.cup.max_slope;
  tilt_axis_ = static_cast<std::int64_t>(std::floor(1024.0 * std::exp(2.0 * b * m) + 0.5));
  tilt_diag_ = static_cast<std::int64_t>(std::floor(1024.0 * std::exp(2.0 * std::sqrt(2.0) * b * m) + 0.5));
  length_ = static_cast<std::int64_t>(std::floor(config_.cup.part_length * 1024.0 + 0.5));
  for (int k = 0; k < kDirections; ++k) {
    dirs_[k][0] = static_cast<int>(std::floor(1024.0 * std::cos(k * kPi / kDirections) + 0.5));
    dirs_[k][1] = static_cast<int>(std::floor(1024.0 * std::sin(k * kPi / kDirections) + 0.5));
  }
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
  sees_parts_ = false;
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
      for (int i = 0; i < g.width; ++i) {
        row_[static_cast<std::size_t>(i)] = static_cast<std::int32_t>(std::max<std::int64_t>(score[i], 0));
        sees_parts_ |= score[i] >= threshold_;
      }
      const std::size_t off = static_cast<std::size_t>(j) * static_cast<std::size_t>(g.width);
      extra_ops_ += static_cast<std::uint64_t>(g.width) + peaks_.scan_row(row_.data(), masked_ ? mask_.data() + off : nullptr, g, j);
      if (filter_.done()) {
        stage_ = peaks_.size() > 0 ? Stage::Regions : Stage::Done;
        // The aims walk the image beyond the output rows' reach: the sums of every row.
        if (stage_ == Stage::Regions) filter_.integrate_all();
      }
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
  // From the region's centre along its top line to the middle (top_line_aim), and the checks there.
  const double rx = g.x0 + g.stride * mi, ry = g.y0 + g.stride * mj;
  std::int64_t ax = 0, ay = 0;
  bool face = false;
  if (!top_line_aim(static_cast<std::int64_t>(std::floor(rx * 1024 + 0.5)), static_cast<std::int64_t>(std::floor(ry * 1024 + 0.5)), ax, ay, face))
    return;
  Holdsite h;
  h.x = p.x, h.y = p.y;
  h.cx = static_cast<double>(ax) / 1048576.0;
  h.cy = static_cast<double>(ay) / 1048576.0;
  // The lip's square at the middle must be one flat, unbroken patch (another part across the top,
  // an edge or a hole there) reaching T, and face the cup within its tilt: the lip centred on the
  // aim's pixel, tested as a grid cell is.
  const int ax_px = static_cast<int>(std::floor(h.cx + 0.5)), ay_px = static_cast<int>(std::floor(h.cy + 0.5));
  extra_ops_ += 4 + 37 + 40 + 1;
  const std::int64_t at = filter_.score_at(ax_px, ay_px);
  if (at < threshold_) return;
  // An end face turned beyond the bellows (seen on the tuning piles: faces of cylinders pitched
  // 40-60° aimed at, never sealed) is darker than cup_face_T though flat and level-looking.
  if (face && at < face_threshold_) return;
  const int half = config_.cup.window.margin();
  if (tilted(ax_px - half, ay_px - half)) return;
  const double d2min = std::ceil(config_.D * config_.D - 1e-9);
  extra_ops_ += 5ull * static_cast<std::uint64_t>(count_);
  for (int o = 0; o < count_; ++o) {
    const Holdsite& e = out_[static_cast<std::size_t>(o)];
    if ((e.cx - h.cx) * (e.cx - h.cx) + (e.cy - h.cy) * (e.cy - h.cy) < d2min) return;  // the same top from another region
  }
  extra_ops_ += 8 + (memory_ != nullptr ? 3ull * static_cast<std::uint64_t>(memory_->size()) : 0);
  // Where the cup goes, not just the peak, must be clear of the failures: a region's other
  // peaks would aim at the same place again.
  if (memory_ != nullptr && memory_->inhibited(static_cast<int>(std::lround(h.cx)), static_cast<int>(std::lround(h.cy)))) return;
  const int b = config_.cup.window.block();
  h.magnitude = static_cast<double>(p.magnitude) / (b * b);
  h.rank = count_ + 1;
  out_[static_cast<std::size_t>(count_++)] = h;
}

int CupProposer::walk(std::int64_t X, std::int64_t Y, int c, int s, bool& clean, int& blocks) const {
  const int b = config_.cup.window.block(), hb = b / 2, W = filter_.image_width(), H = filter_.image_height();
  const int L = config_.cup.window.lip;
  const int tmax = static_cast<int>(std::floor(config_.cup.part_length)) + L, look = L + 3;
  // A block's sum centred on the line t pixels on; -1 past the image's border.
  const auto block = [&](int t) -> std::int64_t {
    const int px = static_cast<int>((X + static_cast<std::int64_t>(t) * c + 512) >> 10);
    const int py = static_cast<int>((Y + static_cast<std::int64_t>(t) * s + 512) >> 10);
    const int x0 = px - hb, y0 = py - hb;
    if (x0 < 0 || y0 < 0 || x0 + b > W || y0 + b > H) return -1;
    return filter_.box_sum(x0, y0, b);
  };
  clean = false;
  std::int64_t back2 = block(0), back1 = back2;  // the blocks two and one pixel back
  for (int t = 1; t <= tmax; ++t) {
    const std::int64_t v = block(t);
    if (v < 0) return blocks = t, -1;
    const std::int64_t ref = t >= 2 ? back2 : back1;
    if (v * kDropNum > ref * kDropDen) return blocks = t, 2 * t - 1;  // a rise: something above the top
    if (v * kDropDen < ref * kDropNum) {
      for (int u = t + 1; u <= t + look; ++u) {
        const std::int64_t w = block(u);
        if (w < 0) return clean = true, blocks = u, 2 * t - 1;
        if (w > ref) return blocks = u, 2 * t - 1;  // brighter than the top beyond: it runs under a higher part
      }
      return clean = true, blocks = t + look, 2 * t - 1;
    }
    back2 = back1, back1 = v;
  }
  return blocks = tmax, -1;
}

bool CupProposer::top_line_aim(std::int64_t X, std::int64_t Y, std::int64_t& ax, std::int64_t& ay, bool& face) {
  const Gray8View img = filter_.image();
  const int W = img.width, H = img.height, h = config_.cup.window.margin();
  const int px = static_cast<int>((X + 512) >> 10), py = static_cast<int>((Y + 512) >> 10);
  // The structure tensor over the lip's square: the top line is the direction of least change.
  const int y0 = std::max(py - h, 1), y1 = std::min(py + h, H - 2), x0 = std::max(px - h, 1), x1 = std::min(px + h, W - 2);
  std::int64_t jxx = 0, jyy = 0, jxy = 0;
  for (int y = y0; y <= y1; ++y) {
    const std::uint8_t *r = img.row(y), *up = img.row(y - 1), *dn = img.row(y + 1);
    for (int x = x0; x <= x1; ++x) {
      const std::int64_t gx = static_cast<std::int64_t>(r[x + 1]) - r[x - 1], gy = static_cast<std::int64_t>(dn[x]) - up[x];
      jxx += gx * gx, jyy += gy * gy, jxy += gx * gy;
    }
  }
  extra_ops_ += 8ull * static_cast<std::uint64_t>(std::max(0, y1 - y0 + 1)) * static_cast<std::uint64_t>(std::max(0, x1 - x0 + 1));
  int k = 0;
  std::int64_t best = 0;
  for (int d = 0; d < kDirections; ++d) {
    const std::int64_t c = dirs_[d][0], s = dirs_[d][1];
    const std::int64_t e = c * c * jxx + 2 * c * s * jxy + s * s * jyy;
    if (d == 0 || e < best) best = e, k = d;
  }
  extra_ops_ += 7ull * kDirections;
  const int c = dirs_[k][0], s = dirs_[k][1];
  bool cp = false, cm = false;
  int np = 0, nm = 0;
  const int ep = walk(X, Y, c, s, cp, np), em = walk(X, Y, -c, -s, cm, nm);
  extra_ops_ += 12ull * static_cast<std::uint64_t>(np + nm + 2);
  const bool whole = ep >= 0 && em >= 0 && static_cast<std::int64_t>(ep + em) * 512 >= length_ - 1024 * kLengthSlack;
  std::int64_t t2;  // 1/1024 px along (c, s)
  face = !whole && cp && cm;
  if (whole || (cp && cm)) {
    t2 = static_cast<std::int64_t>(ep - em) * 256;  // the middle between the two ends
  } else if (cp) {
    t2 = static_cast<std::int64_t>(ep) * 512 - length_ / 2;  // half the part from the one end seen
    if (em >= 0 && t2 <= -static_cast<std::int64_t>(em) * 512) return false;
  } else if (cm) {
    t2 = -static_cast<std::int64_t>(em) * 512 + length_ / 2;
    if (ep >= 0 && t2 >= static_cast<std::int64_t>(ep) * 512) return false;
  } else {
    return false;
  }
  ax = X * 1024 + t2 * c;
  ay = Y * 1024 + t2 * s;
  return true;
}

bool CupProposer::tilted(int left, int top) const {
  const int b = config_.cup.window.block();
  std::int64_t B[9];
  for (int k = 0; k < 9; ++k) B[k] = filter_.box_sum(left + (k % 3) * b, top + (k / 3) * b, b);
  const std::int64_t pairs[4][3] = {{B[0] + B[3] + B[6], B[2] + B[5] + B[8], tilt_axis_},
                                    {B[0] + B[1] + B[2], B[6] + B[7] + B[8], tilt_axis_},
                                    {B[0], B[8], tilt_diag_},
                                    {B[2], B[6], tilt_diag_}};
  for (const auto& q : pairs)
    if (std::max(q[0], q[1]) * 1024 > std::min(q[0], q[1]) * q[2]) return true;
  return false;
}

}  // namespace holdsite
