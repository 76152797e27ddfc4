#include "holdsite/vision/cup_filter.hpp"

#include <algorithm>
#include <cmath>
#include <string>

#include "holdsite/error.hpp"

namespace holdsite {

void CupWindow::validate() const {
  if (lip < 3 || lip % 3 != 0 || (lip / 3) % 2 == 0 || lip > 3 * 255)
    throw ConfigError("lip = " + std::to_string(lip) + ": expected 3 times an odd block side (3, 9, 15, ... 765), the lip's diameter in pixels");
  if (max_spread < 0 || max_spread > 255) throw ConfigError("max_spread = " + std::to_string(max_spread) + ": expected grey levels in 0..255");
  if (max_var < 0 || max_var > 255 * 255) throw ConfigError("max_var = " + std::to_string(max_var) + ": expected a grey variance in 0..65025");
}

void CupConfig::validate() const {
  try {
    window.validate();
  } catch (const ConfigError& e) {
    throw ConfigError(std::string("cup_") + e.what());  // the keys' names: cup_lip, cup_max_spread, cup_max_var
  }
  if (!(T > 0.0) || !(T <= 255.0))
    throw ConfigError("cup_T (the worst block's mean, grey levels) must be in (0, 255], got " + std::to_string(T));
  if (!(part_length >= 1.0) || !(part_length <= 8192.0))
    throw ConfigError("cup_part_length (the part's length along its top line, pixels) must be in [1, 8192], got " + std::to_string(part_length));
  if (!(max_slope > 0.0) || !(max_slope <= 1.0))
    throw ConfigError("cup_max_slope (natural log of brightness a pixel) must be in (0, 1], got " + std::to_string(max_slope));
  if (!(face_T > 0.0) || !(face_T <= 255.0))
    throw ConfigError("cup_face_T (an end face's worst block's mean, grey levels) must be in (0, 255], got " + std::to_string(face_T));
}

std::int32_t CupConfig::threshold_sum() const {
  const int b = window.block();
  return static_cast<std::int32_t>(std::max(1.0, std::ceil(T * b * b - 1e-9)));
}

std::int32_t CupConfig::face_threshold_sum() const {
  const int b = window.block();
  return static_cast<std::int32_t>(std::max(1.0, std::ceil(face_T * b * b - 1e-9)));
}

CupFilter::CupFilter(const CupWindow& window, int image_width, int image_height, int stride)
    : window_(window), width_(image_width), height_(image_height) {
  window_.validate();
  if (stride < 1) throw ConfigError("stride must be >= 1, got " + std::to_string(stride));
  const int L = window_.lip;
  if (image_width < L || image_height < L)
    throw ConfigError("image of " + std::to_string(image_width) + "x" + std::to_string(image_height) + " pixels is smaller than the lip's " +
                      std::to_string(L) + "x" + std::to_string(L));
  if (image_width > 32767 || image_height > 32767)
    throw ConfigError("image of " + std::to_string(image_width) + "x" + std::to_string(image_height) + " pixels is too large (at most 32767 per side)");
  const int h = window_.margin();
  grid_.x0 = grid_.y0 = h;
  grid_.stride = stride;
  grid_.width = (image_width - 1 - 2 * h) / stride + 1;
  grid_.height = (image_height - 1 - 2 * h) / stride + 1;
  const auto cells = static_cast<std::size_t>(width_ + 1) * static_cast<std::size_t>(height_ + 1);
  s1_.assign(cells, 0);
  s2_.assign(cells, 0);
  score_.assign(static_cast<std::size_t>(grid_.size()), kRejected);
}

void CupFilter::begin(Gray8View image) {
  if (image.width != width_ || image.height != height_)
    throw ConfigError("image of " + std::to_string(image.width) + "x" + std::to_string(image.height) + " pixels, the cup filter was made for " +
                      std::to_string(width_) + "x" + std::to_string(height_));
  image_ = image;
  rows_integrated_ = 0;
  next_row_ = 0;
  ops_ = 0;
}

// Integral-image rows 1..rows (image rows 0..rows−1): a row's running sum plus the row above.
void CupFilter::integrate_to(int rows) {
  const auto W1 = static_cast<std::size_t>(width_ + 1);
  for (; rows_integrated_ < rows; ++rows_integrated_) {
    const int y = rows_integrated_;
    const std::uint8_t* src = image_.row(y);
    std::int64_t run1 = 0, run2 = 0;
    const std::size_t above = static_cast<std::size_t>(y) * W1, here = above + W1;
    for (int x = 0; x < width_; ++x) {
      const std::int64_t v = src[x];
      run1 += v;
      run2 += v * v;
      const auto k = static_cast<std::size_t>(x) + 1;
      s1_[here + k] = s1_[above + k] + run1;
      s2_[here + k] = s2_[above + k] + run2;
    }
    ops_ += 5ULL * static_cast<std::uint64_t>(width_);  // two sums of one, one square and two of the other
  }
}

std::uint64_t CupFilter::integrate_all() {
  const std::uint64_t before = ops_;
  integrate_to(height_);
  return ops_ - before;
}

std::int64_t CupFilter::box(const std::vector<std::int64_t>& s, int x0, int y0, int size) const {
  const auto W1 = static_cast<std::size_t>(width_ + 1);
  const auto r0 = static_cast<std::size_t>(y0) * W1, r1 = static_cast<std::size_t>(y0 + size) * W1;
  const auto c0 = static_cast<std::size_t>(x0), c1 = static_cast<std::size_t>(x0 + size);
  return s[r1 + c1] - s[r0 + c1] - s[r1 + c0] + s[r0 + c0];
}

std::int64_t CupFilter::cell(int left, int top) const {
  const int L = window_.lip, b = window_.block();
  const std::int64_t n = static_cast<std::int64_t>(L) * L;
  std::int64_t worst = box(s1_, left, top, b), best = worst;
  for (int k = 1; k < 9; ++k) {
    const std::int64_t v = box(s1_, left + (k % 3) * b, top + (k / 3) * b, b);
    worst = std::min(worst, v);
    best = std::max(best, v);
  }
  const std::int64_t t1 = box(s1_, left, top, L), t2 = box(s2_, left, top, L);
  const bool flat = best - worst <= static_cast<std::int64_t>(window_.max_spread) * b * b &&
                    n * t2 - t1 * t1 <= static_cast<std::int64_t>(window_.max_var) * n * n;
  return flat ? worst : kRejected;
}

std::int64_t CupFilter::score_at(int x, int y) const {
  const int h = window_.margin(), L = window_.lip;
  if (x - h < 0 || y - h < 0 || x - h + L > width_ || y - h + L > rows_integrated_) return kRejected;
  return cell(x - h, y - h);
}

bool CupFilter::step() {
  if (done()) return false;
  const int j = next_row_;
  const int L = window_.lip, h = window_.margin();
  const int top = grid_.y(j) - h;
  integrate_to(top + L);
  std::int64_t* out = score_.data() + static_cast<std::ptrdiff_t>(j) * grid_.width;
  for (int i = 0; i < grid_.width; ++i) out[i] = cell(grid_.x(i) - h, top);
  // Per cell: nine block sums and two window sums of three each, the spread, n·ΣI² − (ΣI)².
  ops_ += static_cast<std::uint64_t>(grid_.width) * (9 * 3 + 2 * 3 + 1 + 3);
  ++next_row_;
  return !done();
}

}  // namespace holdsite
