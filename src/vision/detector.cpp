#include "holdsite/detector.hpp"

#include <cmath>
#include <limits>
#include <string>

#include "holdsite/error.hpp"

namespace holdsite {

void DetectorConfig::validate() const {
  window.validate();
  if (S < 1 || S > PeakList::kMaxS)
    throw ConfigError("S (number of holdsites) must be in 1.." + std::to_string(PeakList::kMaxS) +
                      ", got " + std::to_string(S));
  if (!(T > 0.0) || !std::isfinite(T))
    throw ConfigError("T (threshold, gray levels) must be a finite number > 0, got " + std::to_string(T));
  if (!(D >= 0.0) || !std::isfinite(D) || D > 1e6)
    throw ConfigError("D (minimum distance, pixels) must be a finite number >= 0, got " + std::to_string(D));
  if (stride < 1 || stride > 16) throw ConfigError("stride must be in 1..16, got " + std::to_string(stride));
}

static DetectorConfig validated(const DetectorConfig& c) {
  c.validate();
  return c;
}

Detector::Detector(const DetectorConfig& config, int image_width, int image_height, std::uint32_t max_value)
    : config_(validated(config)),
      filter_(config.window, image_width, image_height, config.stride, max_value),
      rot45_(config.window, 45.0),
      rot135_(config.window, 135.0) {
  // Thresholds move to numerator units once, here, so the scan compares integers only.
  const double t = std::ceil(config_.T * static_cast<double>(config_.window.denominator()) - 1e-9);
  const double tmax = static_cast<double>(std::numeric_limits<std::int32_t>::max());
  const auto t_num = static_cast<std::int32_t>(t < 1.0 ? 1.0 : (t > tmax ? tmax : t));
  const auto d2 = static_cast<std::int64_t>(std::ceil(config_.D * config_.D - 1e-9));
  peaks_.configure(config_.S, t_num, d2 < 0 ? 0 : d2);
  mask_.assign(static_cast<std::size_t>(filter_.grid().size()), 0);
  holdsites_.assign(static_cast<std::size_t>(config_.S), Holdsite{});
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
  switch (stage_) {
    case Stage::Filter: {
      const int row = filter_.rows_done();
      filter_.step();
      const Grid& g = filter_.grid();
      const std::size_t off = static_cast<std::size_t>(row) * static_cast<std::size_t>(g.width);
      extra_ops_ += peaks_.scan_row(filter_.magnitude() + off, masked_ ? mask_.data() + off : nullptr, g, row);
      ++slices_;
      if (filter_.done()) stage_ = Stage::Angles;
      return true;
    }
    case Stage::Angles:
      if (img8_.data != nullptr)
        angles(img8_);
      else
        angles(img16_);
      if (memory_ != nullptr) memory_->advance();
      ++slices_;
      stage_ = Stage::Done;
      return false;
    case Stage::Idle:
    case Stage::Done:
      return false;
  }
  return false;
}

template <typename T>
Holdsite Detector::measure(ImageView<T> image, int x, int y) const {
  const double scale = config_.window.scale();
  Holdsite h;
  h.x = x;
  h.y = y;
  h.r0 = filter_.r0_at(x, y) * scale;
  h.r90 = filter_.r90_at(x, y) * scale;
  h.r45 = static_cast<double>(rot45_.numerator_q16(image, x, y)) / 65536.0 * scale;
  h.r135 = static_cast<double>(rot135_.numerator_q16(image, x, y)) / 65536.0 * scale;
  const AngleEstimate paper = paper_angle(h.r0, h.r90, h.r45, h.r135);
  h.angle_paper = paper.angle_deg;
  h.angle_steerable = steerable_angle(h.r0, h.r90, h.r45, h.r135);
  if (config_.angle_method == AngleMethod::Paper) {
    h.angle_deg = h.angle_paper;
    h.ambiguous = paper.ambiguous;
  } else {
    h.angle_deg = h.angle_steerable;
  }
  h.magnitude = (std::max(h.r0, 0.0) + std::max(h.r90, 0.0));
  return h;
}

template Holdsite Detector::measure<std::uint8_t>(Gray8View, int, int) const;
template Holdsite Detector::measure<std::uint16_t>(Gray16View, int, int) const;

template <typename T>
void Detector::angles(ImageView<T> image) {
  const double scale = config_.window.scale();
  count_ = peaks_.size();
  for (int i = 0; i < count_; ++i) {
    const Peak& p = peaks_[i];
    Holdsite h = measure(image, p.x, p.y);
    h.magnitude = p.magnitude * scale;  // exactly the value the list was ranked by
    h.rank = i + 1;
    holdsites_[static_cast<std::size_t>(i)] = h;
    extra_ops_ += rot45_.ops() + rot135_.ops() + 40;
  }
}

}  // namespace holdsite
