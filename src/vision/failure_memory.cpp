#include "holdsite/vision/failure_memory.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>
#include <string>

#include "holdsite/error.hpp"

namespace holdsite {

void FailureMemoryConfig::validate() const {
  if (!(radius >= 0.0) || !std::isfinite(radius))
    throw ConfigError("failure-memory radius must be a finite number >= 0, got " + std::to_string(radius));
  if (images < 0) throw ConfigError("failure-memory images (K) must be >= 0, got " + std::to_string(images));
  if (max_failures < 1)
    throw ConfigError("failure-memory max_failures (n) must be >= 1, got " + std::to_string(max_failures));
  if (capacity < 1 || capacity > 4096)
    throw ConfigError("failure-memory capacity must be in 1..4096, got " + std::to_string(capacity));
}

FailureMemory::FailureMemory(const FailureMemoryConfig& config) : config_(config) {
  config_.validate();
  radius2_ = static_cast<std::int64_t>(std::floor(config_.radius * config_.radius));
  centre2_ = static_cast<std::int64_t>(std::floor(config_.radius * config_.radius / 4));
  sites_.assign(static_cast<std::size_t>(config_.capacity), FailureSite{});
}

static inline std::int64_t d2(int ax, int ay, int bx, int by) {
  const std::int64_t dx = ax - bx, dy = ay - by;
  return dx * dx + dy * dy;
}

bool FailureMemory::record_failure(int x, int y) {
  int near = -1;
  std::int64_t best = 0;
  for (int i = 0; i < count_; ++i) {
    const FailureSite& s = sites_[static_cast<std::size_t>(i)];
    const std::int64_t d = d2(s.x, s.y, x, y);
    if (d <= radius2_ && (near < 0 || d < best)) near = i, best = d;
  }
  if (near < 0) return insert(FailureSite{x, y, 1, config_.images, config_.max_failures <= 1});
  FailureSite& s = sites_[static_cast<std::size_t>(near)];
  ++s.failures;
  s.images_left = config_.images;
  if (s.failures >= config_.max_failures) s.permanent = true;
  if (best <= centre2_) return s.permanent;
  // Near the rim of the site's disc, where a peak a pixel or two further out is not inhibited:
  // remember this spot too, with the site's count.
  const FailureSite here{x, y, s.failures, config_.images, s.permanent};
  insert(here);
  return here.permanent;
}

bool FailureMemory::insert(const FailureSite& fresh) {
  if (count_ < config_.capacity) {
    sites_[static_cast<std::size_t>(count_++)] = fresh;
    return fresh.permanent;
  }
  int victim = -1;
  for (int i = 0; i < count_; ++i) {
    const FailureSite& s = sites_[static_cast<std::size_t>(i)];
    if (!s.permanent && (victim < 0 || s.images_left < sites_[static_cast<std::size_t>(victim)].images_left))
      victim = i;
  }
  if (victim < 0) {
    ++dropped_;
    return false;
  }
  sites_[static_cast<std::size_t>(victim)] = fresh;
  return fresh.permanent;
}

void FailureMemory::advance() {
  // Expired sites stay remembered (inactive) with their failure count, so that a false holdsite
  // that fails again after its inhibition ran out becomes permanent instead of being retried
  // every K + 1 images forever.
  for (int i = 0; i < count_; ++i) {
    FailureSite& s = sites_[static_cast<std::size_t>(i)];
    if (!s.permanent && s.images_left > 0) --s.images_left;
  }
}

void FailureMemory::clear() { count_ = 0; }

void FailureMemory::restore(const std::vector<FailureSite>& sites, std::uint64_t dropped) {
  if (sites.size() > sites_.size())
    throw std::invalid_argument(std::to_string(sites.size()) + " failure sites do not fit memory.capacity " + std::to_string(sites_.size()));
  std::copy(sites.begin(), sites.end(), sites_.begin());
  count_ = static_cast<int>(sites.size());
  dropped_ = dropped;
}

bool FailureMemory::inhibited(int x, int y) const {
  for (int i = 0; i < count_; ++i) {
    const FailureSite& s = sites_[static_cast<std::size_t>(i)];
    if (s.active() && d2(s.x, s.y, x, y) <= radius2_) return true;
  }
  return false;
}

int FailureMemory::active_count() const {
  int n = 0;
  for (int i = 0; i < count_; ++i) n += sites_[static_cast<std::size_t>(i)].active() ? 1 : 0;
  return n;
}

std::uint64_t FailureMemory::rasterize(const Grid& grid, std::uint8_t* mask) const {
  std::uint64_t ops = static_cast<std::uint64_t>(grid.size());
  for (int k = 0; k < grid.size(); ++k) mask[k] = 0;
  const int r = static_cast<int>(std::floor(config_.radius));
  for (int i = 0; i < count_; ++i) {
    const FailureSite& s = sites_[static_cast<std::size_t>(i)];
    if (!s.active()) continue;
    // Grid cells whose input-pixel position lies within [s - r, s + r] in each axis.
    const int j0 = std::max(0, (s.y - r - grid.y0 + grid.stride - 1) / grid.stride);
    const int j1 = std::min(grid.height - 1, (s.y + r - grid.y0) >= 0 ? (s.y + r - grid.y0) / grid.stride : -1);
    const int i0 = std::max(0, (s.x - r - grid.x0 + grid.stride - 1) / grid.stride);
    const int i1 = std::min(grid.width - 1, (s.x + r - grid.x0) >= 0 ? (s.x + r - grid.x0) / grid.stride : -1);
    for (int j = j0; j <= j1; ++j)
      for (int c = i0; c <= i1; ++c) {
        ++ops;
        if (d2(grid.x(c), grid.y(j), s.x, s.y) <= radius2_) mask[j * grid.width + c] = 1;
      }
  }
  return ops;
}

}  // namespace holdsite
