// CameraModel's text form (camera_model.hpp): save then load gives back the same model bit for
// bit (the calibration file and the controller's checkpoints depend on it), and a damaged text
// is refused with the line and what is wrong.
#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>
#include <vector>

#include "check.hpp"
#include "holdsite/control/camera_model.hpp"

namespace {

using holdsite::CalibrationError;
using holdsite::CameraModel;
using holdsite::Correspondence;

// A slightly tilted, turned, non-linear camera: enough that every coefficient is non-zero.
std::vector<Correspondence> plane(double z) {
  std::vector<Correspondence> out;
  for (int j = 0; j < 7; ++j)
    for (int i = 0; i < 7; ++i) {
      const double x = 0.35 + (i - 3) * 0.04 + 0.01 * z, y = 0.35 + (j - 3) * 0.04 - 0.003 * z;
      const double u = 64 + (x - 0.35) / 0.0028 + 0.7 * std::sin(3 * i + j) + 1e-3 * (i * i) * (1 + z);
      const double v = 64 - (y - 0.35) / 0.0029 + 0.3 * (i - 3) * (1 + z) + 0.5 * std::cos(i * j);
      out.push_back({u, v, x, y});
    }
  return out;
}

bool same(const CameraModel& a, const CameraModel& b) {
  if (a.valid() != b.valid() || a.z_low() != b.z_low() || a.z_high() != b.z_high()) return false;
  for (int p = 0; p < 2; ++p) {
    if (a.rms_residual(p) != b.rms_residual(p)) return false;
    for (int o = 0; o < 2; ++o)
      for (int q = 0; q < 6; ++q)
        if (a.coefficient(p, o, q) != b.coefficient(p, o, q)) return false;
  }
  return true;
}

std::string refusal(const std::string& text) {
  try {
    CameraModel::from_text(text, "cal.txt");
  } catch (const CalibrationError& e) {
    return e.what();
  }
  return "";
}

void round_trip() {
  const CameraModel m = CameraModel::fit(0.1, plane(0.1), 0.2, plane(0.2));
  CHECK(m.valid());
  CHECK(m.rms_residual(0) > 0 && m.rms_residual(1) > 0);
  const std::string text = m.to_text();
  const CameraModel back = CameraModel::from_text(text);
  CHECK(same(m, back));
  CHECK(back.to_text() == text);
  // Same lines of sight, exactly.
  const auto a = m.point_at_z(17.3, 101.9, 0.03), b = back.point_at_z(17.3, 101.9, 0.03);
  CHECK(a == b);
  // Two blocks in one stream, with comments and blank lines between: each load takes its own.
  const CameraModel m2 = CameraModel::fit(0.12, plane(0.12), 0.25, plane(0.25));
  std::stringstream s;
  s << "# bin A\n";
  m.save(s);
  s << "\n# bin B\n";
  m2.save(s);
  s << "after\n";
  CHECK(same(CameraModel::load(s), m));
  CHECK(same(CameraModel::load(s), m2));
  std::string rest;
  std::getline(s, rest);
  CHECK(rest == "after");
  // Scale: about 2.8-2.9 mm per pixel, as the synthetic camera was made.
  const double mpp = m.metres_per_pixel(0, 64, 64);
  CHECK(mpp > 0.0027 && mpp < 0.0030);
}

void refuses_damage() {
  const std::string good = CameraModel::fit(0.1, plane(0.1), 0.2, plane(0.2)).to_text();
  CHECK(refusal(good).empty());
  CHECK(refusal("").find("no camera model") != std::string::npos);
  CHECK(refusal("hello\n").find("line 1: expected 'camera_model 1'") != std::string::npos);
  std::string v2 = good;
  v2.replace(v2.find("camera_model 1"), 14, "camera_model 2");
  CHECK(refusal(v2).find("version 2 is not known") != std::string::npos);
  std::string cut = good.substr(0, good.find("c 1 Y"));
  CHECK(refusal(cut).find("ends without 'end camera_model'") != std::string::npos);
  std::string missing = good;
  missing.erase(missing.find("c 1 Y"), missing.find('\n', missing.find("c 1 Y")) - missing.find("c 1 Y") + 1);
  CHECK(refusal(missing).find("no coefficients for plane 1 Y") != std::string::npos);
  std::string nan = good;
  nan.replace(nan.find("rms ") + 4, 1, "x");
  CHECK(refusal(nan).find("line 3: '") != std::string::npos);
  std::string flipped = good;
  flipped.replace(flipped.find("z "), flipped.find('\n', flipped.find("z ")) - flipped.find("z "), "z 0.3 0.2");
  CHECK(refusal(flipped).find("is not above z_low") != std::string::npos);
  bool threw = false;
  try {
    CameraModel().to_text();
  } catch (const CalibrationError&) {
    threw = true;
  }
  CHECK(threw);
}

}  // namespace

int main() {
  round_trip();
  refuses_damage();
  return check_summary();
}
