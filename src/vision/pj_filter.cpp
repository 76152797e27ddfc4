#include "holdsite/pj_filter.hpp"

#include <string>
#include <type_traits>

#include "holdsite/error.hpp"

namespace holdsite {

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
  Grid g;
  g.x0 = h;
  g.y0 = h;
  g.stride = stride;
  g.width = (image_width - 1 - 2 * h) / stride + 1;
  g.height = (image_height - 1 - 2 * h) / stride + 1;
  return g;
}

PJFilter::PJFilter(const PJWindow& window, int image_width, int image_height, int stride,
                   std::uint32_t max_value)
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
  integral_.assign(iw * (static_cast<std::size_t>(height_) + 1), 0u);
  d0_.assign(iw, 0u);
  dout_.assign(iw, 0u);
  dplus_.assign(iw, 0u);
  r0_.assign(static_cast<std::size_t>(grid_.size()), 0);
  r90_.assign(static_cast<std::size_t>(grid_.size()), 0);
  mag_.assign(static_cast<std::size_t>(grid_.size()), 0);
}

void PJFilter::begin(Gray8View image) {
  src8_ = image.data;
  src16_ = nullptr;
  src_stride_ = image.stride;
  rows_integrated_ = 0;
  next_row_ = 0;
  ops_ = 0;
}

void PJFilter::begin(Gray16View image) {
  src8_ = nullptr;
  src16_ = image.data;
  src_stride_ = image.stride;
  rows_integrated_ = 0;
  next_row_ = 0;
  ops_ = 0;
}

template <typename T>
void PJFilter::integrate_rows_to(int rows) {
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  const T* src = std::is_same<T, std::uint8_t>::value ? reinterpret_cast<const T*>(src8_)
                                                      : reinterpret_cast<const T*>(src16_);
  for (int y = rows_integrated_; y < rows; ++y) {
    const T* g = src + static_cast<std::ptrdiff_t>(y) * src_stride_;
    const std::uint32_t* above = integral_.data() + static_cast<std::size_t>(y) * iw;
    std::uint32_t* out = integral_.data() + static_cast<std::size_t>(y + 1) * iw;
    std::uint32_t run = 0;
    out[0] = 0;
    for (int x = 0; x < width_; ++x) {
      run += g[x];
      out[x + 1] = above[x + 1] + run;
    }
  }
  ops_ += 2ull * static_cast<std::uint64_t>(width_) * static_cast<std::uint64_t>(rows - rows_integrated_);
  rows_integrated_ = rows;
}

void PJFilter::integrate_until(int rows) {
  if (rows > height_) rows = height_;
  if (rows <= rows_integrated_) return;
  if (src8_ != nullptr)
    integrate_rows_to<std::uint8_t>(rows);
  else
    integrate_rows_to<std::uint16_t>(rows);
}

std::uint32_t PJFilter::box(int x0, int y0, int x1, int y1) const {
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  const std::uint32_t* I = integral_.data();
  return I[y1 * iw + x1] - I[y0 * iw + x1] - I[y1 * iw + x0] + I[y0 * iw + x0];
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
  const int j = next_row_;
  const int cy = grid_.y(j);
  const int hw = window_.half_width(), hl = window_.half_length(), hp = window_.half_plus();
  integrate_until(cy + window_.margin() + 1);

  // Row differences of the integral image: column sums over the window's rows (the paper's
  // buffer B for R0, and the plus and whole-window column sums for R90), as running sums in x.
  const std::size_t iw = static_cast<std::size_t>(width_) + 1;
  const std::uint32_t* I = integral_.data();
  const std::uint32_t* a0 = I + static_cast<std::size_t>(cy - hw) * iw;
  const std::uint32_t* b0 = I + static_cast<std::size_t>(cy + hw + 1) * iw;
  const std::uint32_t* ao = I + static_cast<std::size_t>(cy - hl) * iw;
  const std::uint32_t* bo = I + static_cast<std::size_t>(cy + hl + 1) * iw;
  const std::uint32_t* ap = I + static_cast<std::size_t>(cy - hp) * iw;
  const std::uint32_t* bp = I + static_cast<std::size_t>(cy + hp + 1) * iw;
  std::uint32_t* d0 = d0_.data();
  std::uint32_t* dout = dout_.data();
  std::uint32_t* dplus = dplus_.data();
  for (std::size_t x = 0; x < iw; ++x) {
    d0[x] = b0[x] - a0[x];
    dout[x] = bo[x] - ao[x];
    dplus[x] = bp[x] - ap[x];
  }

  const std::int32_t two_lm = 2 * window_.Lm, lp = window_.Lp;
  const int s = grid_.stride;
  std::int32_t* r0 = r0_.data() + static_cast<std::size_t>(j) * grid_.width;
  std::int32_t* r90 = r90_.data() + static_cast<std::size_t>(j) * grid_.width;
  std::int32_t* mag = mag_.data() + static_cast<std::size_t>(j) * grid_.width;
  for (int i = 0, cx = grid_.x0; i < grid_.width; ++i, cx += s) {
    const std::uint32_t out0 = d0[cx + hl + 1] - d0[cx - hl];
    const std::uint32_t p0 = d0[cx + hp + 1] - d0[cx - hp];
    const std::uint32_t out9 = dout[cx + hw + 1] - dout[cx - hw];
    const std::uint32_t p9 = dplus[cx + hw + 1] - dplus[cx - hw];
    std::int32_t v0 = two_lm * static_cast<std::int32_t>(p0) - lp * static_cast<std::int32_t>(out0 - p0);
    std::int32_t v9 = two_lm * static_cast<std::int32_t>(p9) - lp * static_cast<std::int32_t>(out9 - p9);
    v0 = v0 > 0 ? v0 : 0;
    v9 = v9 > 0 ? v9 : 0;
    r0[i] = v0;
    r90[i] = v9;
    mag[i] = v0 + v9;
  }
  ops_ += 3ull * iw + 18ull * static_cast<std::uint64_t>(grid_.width);
  ++next_row_;
  return !done();
}

}  // namespace holdsite
