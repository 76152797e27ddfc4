// The bin model's wall band (bin_model.hpp, Detector::set_wall_band): on a synthetic frame of an
// empty bin as the wide camera sees it — a bare floor of gray 40 between darker walls of gray 20
// — the PJ filter peaks along the floor's edges (one minus band on the wall, M up to twice the
// step), and those are no parts; a bright bar lying along a wall's foot still is one.
#include <cmath>
#include <cstdint>
#include <vector>

#include "check.hpp"
#include "holdsite/control/bin_model.hpp"
#include "holdsite/control/camera_model.hpp"
#include "holdsite/control/controller_config.hpp"
#include "holdsite/vision/detector.hpp"

using namespace holdsite;

namespace {
constexpr int kN = 172;
constexpr double kPx = 0.36 / 128;  // m a pixel, the image centre over the bin's floor centre

// An ideal vertical camera over bin A (rows towards −y), fitted from exact correspondences.
CameraModel camera(const ControllerConfig& c) {
  const auto plane = [&](double) {
    std::vector<Correspondence> out;
    for (int j = 0; j < 7; ++j)
      for (int i = 0; i < 7; ++i) {
        const double u = 20 + 22 * i, v = 20 + 22 * j;
        out.push_back({u, v, c.cell.bin_center[0][0] + (u - (kN - 1) / 2.0) * kPx, c.cell.bin_center[0][1] - (v - (kN - 1) / 2.0) * kPx});
      }
    return out;
  };
  return CameraModel::fit(c.cell.floor_z + 0.08, plane(0), c.cell.floor_z + 0.18, plane(1));
}

// Gray 40 over the floor (0.36 m square, 128 px), 20 beyond it; `bar`: a bright bar (gray 180,
// 7 px wide, 40 px long) lying along the left wall's foot.
std::vector<std::uint8_t> frame(bool bar) {
  std::vector<std::uint8_t> img(kN * kN);
  const double lo = (kN - 1) / 2.0 - 64, hi = (kN - 1) / 2.0 + 64;
  for (int y = 0; y < kN; ++y)
    for (int x = 0; x < kN; ++x) {
      const bool floor = x >= lo && x < hi && y >= lo && y < hi;
      const bool on_bar = bar && x >= lo && x < lo + 7 && y >= 66 && y < 106;
      img[static_cast<std::size_t>(y) * kN + x] = on_bar ? 180 : floor ? 40 : 20;
    }
  return img;
}
}  // namespace

int main() {
  ControllerConfig config;
  config.image_width = config.image_height = kN;
  const CameraModel cam = camera(config);
  CHECK(cam.valid());
  CHECK(std::abs(beyond_floor_edge(config, cam, 0, (kN - 1) / 2.0, (kN - 1) / 2.0) + 0.18) < 1e-6);

  Detector det(DetectorConfig{}, kN, kN);
  const std::vector<std::uint8_t> band = wall_band(config, cam, 0, det.grid(), det.band_reach());
  CHECK(band.size() == static_cast<std::size_t>(det.grid().size()));
  // A band along the floor's edges and over the walls, the floor's middle left out.
  const Grid& g = det.grid();
  const auto at = [&](int i, int j) { return band[static_cast<std::size_t>(j) * g.width + i]; };
  CHECK(at(0, 0) == 1 && at(g.width - 1, g.height / 2) == 1 && at(g.width / 2, 0) == 1);
  CHECK(at(g.width / 2, g.height / 2) == 0);
  // The band's inner edge: the window's reach (band_reach px) inside the floor's edge.
  for (int i = 0; i < g.width; ++i) {
    const double inside = -beyond_floor_edge(config, cam, 0, g.x(i), g.y(g.height / 2)) / kPx;
    if (std::abs(inside - det.band_reach()) > 1.01) CHECK(at(i, g.height / 2) == (inside < det.band_reach()));
  }

  const std::vector<std::uint8_t> empty = frame(false), with_bar = frame(true);
  // Without the bin model: the floor's edges are taken for holdsites (the cause, shown).
  CHECK(det.detect(Gray8View(empty.data(), kN, kN)) > 0);
  CHECK(det.holdsite(0).magnitude >= DetectorConfig{}.T);
  // With it: the empty bin is empty.
  det.set_wall_band(band.data());
  CHECK(det.detect(Gray8View(empty.data(), kN, kN)) == 0);
  CHECK(det.wall_band_dropped() > 0);
  // A part at the wall's foot is still a holdsite, across the bar.
  CHECK(det.detect(Gray8View(with_bar.data(), kN, kN)) >= 1);
  const Holdsite& h = det.holdsite(0);
  const double lo = (kN - 1) / 2.0 - 64;
  CHECK(std::abs(h.cx - (lo + 3)) <= 2.5 && h.cy >= 66 && h.cy < 106);
  // Switched off ([cell] wall_band = false): no band at all.
  config.cell.wall_band = false;
  CHECK(wall_band(config, cam, 0, det.grid(), det.band_reach()).empty());
  return check_summary();
}
