#include "holdsite/vision/orientation.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "holdsite/error.hpp"
#include "holdsite/units.hpp"

namespace holdsite {

namespace {
constexpr double kDeg = kDegPerRad;

double wrap180(double a) {
  a = std::fmod(a, 180.0);
  if (a < 0.0) a += 180.0;
  if (a >= 180.0) a -= 180.0;
  return a;
}
}  // namespace

RotatedPJ::RotatedPJ(const PJWindow& window, double angle_deg) : window_(window), angle_deg_(angle_deg) {
  window.validate();
  const double t = angle_deg / kDeg;
  const double c = std::cos(t), s = std::sin(t);
  const int hl = window.half_length(), hw = window.half_width(), hp = window.half_plus();
  // Offsets reach at most sqrt(hl² + hw²) + 1 from the centre: a dense scratch square.
  const int r = static_cast<int>(std::ceil(std::sqrt(double(hl) * hl + double(hw) * hw))) + 2;
  const int side = 2 * r + 1;
  std::vector<std::int64_t> dense(static_cast<std::size_t>(side) * side, 0);
  std::vector<char> used(dense.size(), 0);
  const auto add = [&](int dx, int dy, std::int64_t w) {
    const std::size_t k = static_cast<std::size_t>(dy + r) * side + static_cast<std::size_t>(dx + r);
    dense[k] += w;
    used[k] = 1;
  };
  for (int v = -hw; v <= hw; ++v) {
    for (int u = -hl; u <= hl; ++u) {
      const double ox = u * c - v * s;
      const double oy = u * s + v * c;
      const double fx0 = std::floor(ox), fy0 = std::floor(oy);
      const double fx = ox - fx0, fy = oy - fy0;
      const auto w10 = static_cast<std::int64_t>(std::lround(fx * (1.0 - fy) * 65536.0));
      const auto w01 = static_cast<std::int64_t>(std::lround((1.0 - fx) * fy * 65536.0));
      const auto w11 = static_cast<std::int64_t>(std::lround(fx * fy * 65536.0));
      const std::int64_t w00 = 65536 - w10 - w01 - w11;
      const std::int64_t band = std::abs(u) <= hp ? 2LL * window.Lm : -static_cast<std::int64_t>(window.Lp);
      const int dx = static_cast<int>(fx0), dy = static_cast<int>(fy0);
      add(dx, dy, band * w00);
      add(dx + 1, dy, band * w10);
      add(dx, dy + 1, band * w01);
      add(dx + 1, dy + 1, band * w11);
    }
  }
  int reach = 0;
  for (int dy = -r; dy <= r; ++dy)
    for (int dx = -r; dx <= r; ++dx) {
      const std::size_t k = static_cast<std::size_t>(dy + r) * side + static_cast<std::size_t>(dx + r);
      if (used[k] && dense[k] != 0) {
        kernel_.push_back(Entry{dx, dy, dense[k]});
        reach = std::max(reach, std::max(std::abs(dx), std::abs(dy)));
      }
    }
  reach_ = reach;
}

template <typename T>
std::int64_t RotatedPJ::numerator_q16(ImageView<T> img, int cx, int cy) const {
  std::int64_t sum = 0;
  if (cx - reach_ >= 0 && cy - reach_ >= 0 && cx + reach_ < img.width && cy + reach_ < img.height) {
    const T* centre = img.row(cy) + cx;
    for (const Entry& e : kernel_) sum += e.weight * centre[e.dy * img.stride + e.dx];
  } else {
    // Near an edge, reads take the nearest edge pixel.
    for (const Entry& e : kernel_) {
      const int x = std::clamp(cx + e.dx, 0, img.width - 1);
      const int y = std::clamp(cy + e.dy, 0, img.height - 1);
      sum += e.weight * img.row(y)[x];
    }
  }
  return sum;
}

template std::int64_t RotatedPJ::numerator_q16<std::uint8_t>(Gray8View, int, int) const;
template std::int64_t RotatedPJ::numerator_q16<std::uint16_t>(Gray16View, int, int) const;

AngleEstimate paper_angle(double r0, double r90, double r45, double r135) {
  r0 = std::max(r0, 0.0);
  r90 = std::max(r90, 0.0);
  r45 = std::max(r45, 0.0);
  r135 = std::max(r135, 0.0);
  const auto balance = [](double a, double b) {
    const double hi = std::max(a, b);
    return hi > 0.0 ? std::min(a, b) / hi : -1.0;
  };
  AngleEstimate e;
  if (balance(r0, r90) >= balance(r45, r135)) {
    // 0/90 pair gives |a| in [0, 90]; 45/135 picks a (nearer 45) or 180 − a (nearer 135).
    const double a = std::atan(std::sqrt(r90 / std::max(r0, 1e-300))) * kDeg;
    e.ambiguous = r45 == r135 && a != 0.0 && a != 90.0;
    e.angle_deg = wrap180(r45 >= r135 ? a : 180.0 - a);
  } else {
    // 45/135 pair gives 45 ± b; 0/90 picks the candidate nearer 0 (R0 larger) or 90.
    const double b = std::atan(std::sqrt(r135 / std::max(r45, 1e-300))) * kDeg;
    e.ambiguous = r0 == r90 && b != 0.0 && b != 90.0;
    e.angle_deg = wrap180(r0 >= r90 ? 45.0 - b : 45.0 + b);
  }
  return e;
}

double steerable_angle(double r0, double r90, double r45, double r135) {
  return wrap180(0.5 * std::atan2(r45 - r135, r0 - r90) * kDeg);
}

double two_filter_angle(double r0, double r90) {
  r0 = std::max(r0, 0.0);
  r90 = std::max(r90, 0.0);
  if (r0 == 0.0 && r90 == 0.0) return 0.0;
  return std::atan(std::sqrt(r90 / std::max(r0, 1e-300))) * kDeg;
}

const char* to_string(AngleMethod m) { return m == AngleMethod::Paper ? "paper" : "steerable"; }

AngleMethod angle_method_from_string(const char* name) {
  if (std::strcmp(name, "paper") == 0) return AngleMethod::Paper;
  if (std::strcmp(name, "steerable") == 0) return AngleMethod::Steerable;
  throw ConfigError(std::string("angle_method must be 'paper' or 'steerable', got '") + name + "'");
}

}  // namespace holdsite
