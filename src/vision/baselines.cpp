#include "holdsite/vision/baselines.hpp"

#include <algorithm>
#include <cmath>

#include "holdsite/error.hpp"
#include "holdsite/units.hpp"

namespace holdsite {

namespace {

int clampi(int v, int lo, int hi) { return v < lo ? lo : (v > hi ? hi : v); }
}  // namespace

// ---- blind -----------------------------------------------------------------------------------

BlindProposer::BlindProposer(const DetectorConfig& config, int width, int height, std::uint64_t seed, double empty_gray)
    : config_(config), width_(width), height_(height), state_(seed * 0x9E3779B97F4A7C15ull + 0x2545F4914F6CDD1Dull),
      empty_gray_(static_cast<int>(std::lround(empty_gray))) {
  config_.validate();
  make_grid(config_.window, width, height, config_.stride);  // the same sites the PJ filter covers
  if (!(empty_gray >= 0.0) || empty_gray > 255.0) throw ConfigError("empty_gray must be in 0..255");
  out_.assign(static_cast<std::size_t>(config_.S), Holdsite{});
}

std::uint64_t BlindProposer::next() {  // xorshift64*: deterministic, no allocation
  state_ ^= state_ >> 12;
  state_ ^= state_ << 25;
  state_ ^= state_ >> 27;
  return state_ * 0x2545F4914F6CDD1Dull;
}

bool BlindProposer::begin(Gray8View image, FailureMemory* memory) {
  done_ = true;
  count_ = 0;
  ops_ = 0;
  if (const char* why = frame_error(image, width_, height_)) {
    error_ = why;
    return false;
  }
  error_ = "";
  image_ = image;
  memory_ = memory;
  row_ = 1;
  lo_ = 255 * 9;
  hi_ = 0;
  done_ = false;
  return true;
}

bool BlindProposer::step() {
  if (done_) return false;
  if (row_ < height_ - 1) {
    // One row of 3×3 box sums: the darkest and brightest, to tell an empty bin.
    for (int x = 1; x < width_ - 1; ++x) {
      int s = 0;
      for (int dy = -1; dy <= 1; ++dy)
        for (int dx = -1; dx <= 1; ++dx) s += image_.row(row_ + dy)[x + dx];
      lo_ = std::min(lo_, s);
      hi_ = std::max(hi_, s);
    }
    ops_ += 10ull * static_cast<std::uint64_t>(width_);
    ++row_;
    return true;
  }
  const int m = config_.window.margin();
  if (hi_ - lo_ >= 9 * empty_gray_ && width_ > 2 * m && height_ > 2 * m) {
    for (int k = 0; k < config_.S; ++k) {
      for (int tries = 0; tries < 32; ++tries) {
        const int x = m + static_cast<int>(next() % static_cast<std::uint64_t>(width_ - 2 * m));
        const int y = m + static_cast<int>(next() % static_cast<std::uint64_t>(height_ - 2 * m));
        ops_ += 8;
        if (memory_ != nullptr && memory_->inhibited(x, y)) continue;
        Holdsite h;
        h.x = x;
        h.y = y;
        h.cx = x, h.cy = y;
        h.angle_deg = static_cast<double>(next() % 180000ull) / 1000.0;
        h.rank = count_ + 1;
        out_[static_cast<std::size_t>(count_++)] = h;
        break;
      }
    }
  }
  if (memory_ != nullptr) memory_->advance();
  done_ = true;
  return false;
}

// ---- brightest spot ---------------------------------------------------------------------------

BrightestSpotProposer::BrightestSpotProposer(const DetectorConfig& config, int width, int height, int smooth)
    : config_(config), width_(width), height_(height), smooth_(smooth) {
  config_.validate();
  if (smooth < 1 || smooth % 2 == 0 || smooth > 31) throw ConfigError("smooth must be an odd integer in 1..31");
  grid_ = make_grid(config_.window, width, height, config_.stride);
  margin_ = config_.window.margin();
  const double t = std::ceil(config_.T * smooth * smooth - 1e-9);
  peaks_.configure(config_.S, static_cast<std::int32_t>(t < 1 ? 1 : t),
                   static_cast<std::int64_t>(std::ceil(config_.D * config_.D - 1e-9)));
  box_.assign(static_cast<std::size_t>(grid_.size()), 0);
  mask_.assign(static_cast<std::size_t>(grid_.size()), 0);
  out_.assign(static_cast<std::size_t>(config_.S), Holdsite{});
}

bool BrightestSpotProposer::begin(Gray8View image, FailureMemory* memory) {
  stage_ = 3;
  count_ = 0;
  ops_ = 0;
  if (const char* why = frame_error(image, width_, height_)) {
    error_ = why;
    return false;
  }
  error_ = "";
  image_ = image;
  memory_ = memory;
  row_ = 0;
  lo_ = 255 * smooth_ * smooth_;
  peaks_.clear();
  const bool masked = memory != nullptr && memory->active_count() > 0;
  if (masked)
    ops_ += memory->rasterize(grid_, mask_.data());
  else
    std::fill(mask_.begin(), mask_.end(), std::uint8_t{0});
  stage_ = 0;
  return true;
}

double BrightestSpotProposer::gradient_angle(int cx, int cy) const {
  const int r = config_.window.half_length();
  double jxx = 0, jyy = 0, jxy = 0;
  const auto px = [&](int x, int y) {
    return static_cast<double>(image_.row(clampi(y, 0, height_ - 1))[clampi(x, 0, width_ - 1)]);
  };
  for (int y = cy - r; y <= cy + r; ++y)
    for (int x = cx - r; x <= cx + r; ++x) {
      const double gx = px(x + 1, y) - px(x - 1, y);
      const double gy = px(x, y + 1) - px(x, y - 1);
      jxx += gx * gx;
      jyy += gy * gy;
      jxy += gx * gy;
    }
  double a = rad_to_deg(0.5 * std::atan2(2.0 * jxy, jxx - jyy));
  if (a < 0) a += 180.0;
  if (a >= 180.0) a -= 180.0;
  return a;
}

bool BrightestSpotProposer::step() {
  const int hs = smooth_ / 2;
  switch (stage_) {
    case 0: {  // one grid row of box sums, and the darkest one seen
      const int y = grid_.y(row_);
      for (int i = 0; i < grid_.width; ++i) {
        const int x = grid_.x(i);
        std::int32_t s = 0;
        for (int dy = -hs; dy <= hs; ++dy) {
          const std::uint8_t* r = image_.row(clampi(y + dy, 0, height_ - 1));
          for (int dx = -hs; dx <= hs; ++dx) s += r[clampi(x + dx, 0, width_ - 1)];
        }
        box_[static_cast<std::size_t>(row_) * grid_.width + i] = s;
        lo_ = std::min(lo_, s);
      }
      ops_ += static_cast<std::uint64_t>(grid_.width) * (smooth_ * smooth_ + 2);
      if (++row_ == grid_.height) {
        stage_ = 1;
        row_ = 0;
      }
      return true;
    }
    case 1: {  // brightness above the darkest, through the ordered list
      std::int32_t* row = box_.data() + static_cast<std::size_t>(row_) * grid_.width;
      for (int i = 0; i < grid_.width; ++i) row[i] -= lo_;
      ops_ += static_cast<std::uint64_t>(grid_.width) +
              peaks_.scan_row(row, mask_.data() + static_cast<std::size_t>(row_) * grid_.width, grid_, row_);
      if (++row_ == grid_.height) stage_ = 2;
      return true;
    }
    case 2: {  // angles at the selected spots
      count_ = peaks_.size();
      const int r = config_.window.half_length();
      for (int i = 0; i < count_; ++i) {
        Holdsite h;
        h.x = peaks_[i].x;
        h.y = peaks_[i].y;
        h.cx = h.x, h.cy = h.y;
        h.magnitude = static_cast<double>(peaks_[i].magnitude) / (smooth_ * smooth_);
        h.angle_deg = gradient_angle(h.x, h.y);
        h.rank = i + 1;
        out_[static_cast<std::size_t>(i)] = h;
        ops_ += 10ull * (2 * r + 1) * (2 * r + 1);
      }
      if (memory_ != nullptr) memory_->advance();
      stage_ = 3;
      return false;
    }
    default:
      return false;
  }
}

}  // namespace holdsite
