#include "holdsite/orientation.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include "holdsite/error.hpp"

namespace holdsite {

namespace {
constexpr double kPi = 3.14159265358979323846;
constexpr double kDeg = 180.0 / kPi;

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
  taps_.reserve(static_cast<std::size_t>((2 * hl + 1) * (2 * hw + 1)));
  double reach = 0.0;
  for (int v = -hw; v <= hw; ++v) {
    for (int u = -hl; u <= hl; ++u) {
      const double ox = u * c - v * s;
      const double oy = u * s + v * c;
      const double fx0 = std::floor(ox), fy0 = std::floor(oy);
      const double fx = ox - fx0, fy = oy - fy0;
      Tap tap;
      tap.dx = static_cast<int>(fx0);
      tap.dy = static_cast<int>(fy0);
      tap.w10 = static_cast<std::int32_t>(std::lround(fx * (1.0 - fy) * 65536.0));
      tap.w01 = static_cast<std::int32_t>(std::lround((1.0 - fx) * fy * 65536.0));
      tap.w11 = static_cast<std::int32_t>(std::lround(fx * fy * 65536.0));
      tap.w00 = 65536 - tap.w10 - tap.w01 - tap.w11;
      tap.plus = std::abs(u) <= hp;
      taps_.push_back(tap);
      reach = std::max(reach, std::max(std::abs(ox), std::abs(oy)));
    }
  }
  reach_ = static_cast<int>(std::ceil(reach)) + 1;
}

template <typename T>
std::int64_t RotatedPJ::numerator_q16(ImageView<T> img, int cx, int cy) const {
  std::int64_t plus = 0, minus = 0;
  const bool inside = cx - reach_ >= 0 && cy - reach_ >= 0 && cx + reach_ < img.width && cy + reach_ < img.height;
  for (const Tap& tap : taps_) {
    int x0 = cx + tap.dx, y0 = cy + tap.dy, x1 = x0 + 1, y1 = y0 + 1;
    if (!inside) {
      x0 = std::clamp(x0, 0, img.width - 1);
      x1 = std::clamp(x1, 0, img.width - 1);
      y0 = std::clamp(y0, 0, img.height - 1);
      y1 = std::clamp(y1, 0, img.height - 1);
    }
    const T* r0 = img.row(y0);
    const T* r1 = img.row(y1);
    const std::int64_t v = static_cast<std::int64_t>(tap.w00) * r0[x0] + static_cast<std::int64_t>(tap.w10) * r0[x1] +
                           static_cast<std::int64_t>(tap.w01) * r1[x0] + static_cast<std::int64_t>(tap.w11) * r1[x1];
    (tap.plus ? plus : minus) += v;
  }
  return 2LL * window_.Lm * plus - static_cast<std::int64_t>(window_.Lp) * minus;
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
