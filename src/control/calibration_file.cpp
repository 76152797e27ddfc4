#include "holdsite/control/calibration_file.hpp"

#include <cmath>
#include <cstdio>
#include <ctime>
#include <fstream>
#include <sstream>
#include <vector>

#include "holdsite/error.hpp"

namespace holdsite {

double CameraCalibration::residual_px(int plane) const {
  const double mpp = model.metres_per_pixel(plane, 0.5 * (width - 1), 0.5 * (height - 1));
  return mpp > 0 ? model.rms_residual(plane) / mpp : INFINITY;
}

std::string CalibrationFile::to_text() const {
  std::ostringstream o;
  char buf[96];
  o << "# holdsite calibration file (holdsite calibrate): the two-plane camera model of each bin\n";
  o << "holdsite_calibration 1\n";
  o << "date " << date << '\n';
  for (int b = 0; b < 2; ++b) {
    const CameraCalibration& c = camera[b];
    o << "camera " << (b ? 'B' : 'A') << '\n';
    o << "image_size " << c.width << ' ' << c.height << '\n';
    o << "pose_fingerprint " << (c.pose_fingerprint.empty() ? "-" : c.pose_fingerprint) << '\n';
    std::snprintf(buf, sizeof buf, "residual_px %.4f %.4f\n", c.residual_px(0), c.residual_px(1));
    o << buf;
    std::snprintf(buf, sizeof buf, "residual_mm %.4f %.4f\n", c.residual_mm(0), c.residual_mm(1));
    o << buf;
    c.model.save(o);
  }
  return o.str();
}

CalibrationFile CalibrationFile::from_text(const std::string& text, const std::string& source) {
  const std::string where = "calibration file " + source;
  std::istringstream in(text);
  std::string line;
  int lineno = 0;
  std::vector<std::string> w;
  auto next = [&] {
    while (std::getline(in, line)) {
      ++lineno;
      std::istringstream ls(line);
      w.clear();
      for (std::string x; ls >> x;) {
        if (x[0] == '#') break;
        w.push_back(x);
      }
      if (!w.empty()) return true;
    }
    return false;
  };
  auto fail = [&](const std::string& why) { return ConfigError(where + ", line " + std::to_string(lineno) + ": " + why); };
  auto expect = [&](const char* key, std::size_t n) {
    if (!next()) throw ConfigError(where + ": ends before its '" + key + "' line");
    if (w[0] != key || w.size() != n + 1)
      throw fail(std::string("expected '") + key + "' and " + std::to_string(n) + " value(s), got '" + line + "'");
  };
  auto integer = [&](const std::string& s) {
    char* end = nullptr;
    const long v = std::strtol(s.c_str(), &end, 10);
    if (*end != '\0' || v < 1 || v > 100000) throw fail("'" + s + "' is not an image size in pixels");
    return static_cast<int>(v);
  };
  expect("holdsite_calibration", 1);
  if (w[1] != "1") throw fail("version " + w[1] + " is not known (this build reads 1)");
  CalibrationFile f;
  expect("date", 1);
  f.date = w[1];
  for (int b = 0; b < 2; ++b) {
    const std::string name = b ? "B" : "A";
    expect("camera", 1);
    if (w[1] != name) throw fail("expected camera " + name + ", got camera " + w[1]);
    CameraCalibration& c = f.camera[b];
    expect("image_size", 2);
    c.width = integer(w[1]);
    c.height = integer(w[2]);
    expect("pose_fingerprint", 1);
    c.pose_fingerprint = w[1] == "-" ? "" : w[1];
    expect("residual_px", 2);
    expect("residual_mm", 2);
    try {
      // The model block follows; CameraModel::load reads from the same stream.
      c.model = CameraModel::load(in, where + ", camera " + name);
    } catch (const CalibrationError& e) {
      throw ConfigError(e.what());
    }
    for (int p = 0; p < 2; ++p)
      if (!(c.residual_px(p) <= kMaxCalibrationResidualPx)) {
        char buf[200];
        std::snprintf(buf, sizeof buf, ": camera %s's plane %d (z = %.3f m) fits its dots to %.3f px RMS (%.3f mm), over the bound of %.2f px; calibrate again (holdsite calibrate)",
                      name.c_str(), p, p ? c.model.z_high() : c.model.z_low(), c.residual_px(p), c.residual_mm(p), kMaxCalibrationResidualPx);
        throw ConfigError(where + buf);
      }
  }
  return f;
}

CalibrationFile CalibrationFile::read(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw ConfigError("calibration file " + path + ": cannot be read (make one with holdsite calibrate)");
  std::ostringstream s;
  s << in.rdbuf();
  return from_text(s.str(), path);
}

std::string CalibrationFile::mismatch(int bin, int width, int height, const std::string& pose_fingerprint) const {
  const CameraCalibration& c = camera[bin];
  const std::string name = bin ? "B" : "A";
  if (c.width != width || c.height != height)
    return "it was made for a " + std::to_string(c.width) + "x" + std::to_string(c.height) + " camera " + name + ", this camera " +
           name + " takes " + std::to_string(width) + "x" + std::to_string(height) + " images";
  if (!pose_fingerprint.empty() && !c.pose_fingerprint.empty() && c.pose_fingerprint != pose_fingerprint)
    return "it was made for camera " + name + " with pose fingerprint " + c.pose_fingerprint + ", this camera " + name +
           " has " + pose_fingerprint + " (moved, turned or replaced)";
  return "";
}

std::string utc_now_iso8601() {
  const std::time_t t = std::time(nullptr);
  std::tm tm{};
  gmtime_r(&t, &tm);
  char buf[32];
  std::strftime(buf, sizeof buf, "%Y-%m-%dT%H:%M:%SZ", &tm);
  return buf;
}

}  // namespace holdsite
