// The simulated cell from C++ alone, as the controller's daemon will use it: determinism across
// two cells, a pick of a lone rod by robot-frame commands, refusals, and the census.
#include <cmath>
#include <cstdio>
#include <string>

#include "check.hpp"
#include "holdsite/error.hpp"
#include "holdsite/sim/cell.hpp"
#include "holdsite/units.hpp"

using namespace holdsite::sim;

using holdsite::kPi;

static std::vector<PartState> loaded(std::uint64_t seed, int n, Frame* frame) {
  CellConfig cfg;
  cfg.seed = seed;
  Cell cell(cfg);
  const LoadReport r = cell.load(0, {{PartType::ConnectingRod, n}});
  CHECK(r.settled && r.dropped == n);
  if (frame) *frame = cell.render(0);
  return cell.parts();
}

int main() {
  // Determinism: two cells, same seed → same poses and bytes.
  Frame f1, f2;
  const auto a = loaded(42, 8, &f1), b = loaded(42, 8, &f2);
  CHECK(a.size() == b.size());
  for (std::size_t i = 0; i < a.size() && i < b.size(); ++i) CHECK(a[i].position == b[i].position && a[i].quaternion == b[i].quaternion);
  CHECK(f1.gray == f2.gray && f1.depth == f2.depth && f1.size == 128);

  // A pick of a lone rod across its shaft, near its centre of mass.
  CellConfig cfg;
  cfg.seed = 3;
  Cell cell(cfg);
  cell.load(0, {{PartType::ConnectingRod, 1}});
  const PartState rod = cell.parts()[0];
  double s = 0;
  for (int k = 0; k < 3; ++k) s += (rod.position[static_cast<std::size_t>(k)] - rod.feature_centre[static_cast<std::size_t>(k)]) * rod.feature_axis[static_cast<std::size_t>(k)];
  s = std::fmax(-0.025, std::fmin(0.04, s));
  const double gx = rod.feature_centre[0] + s * rod.feature_axis[0], gy = rod.feature_centre[1] + s * rod.feature_axis[1];
  double w = std::atan2(rod.feature_axis[1], rod.feature_axis[0]) + kPi / 2;
  w = std::fmod(w + kPi / 2 + 4 * kPi, kPi) - kPi / 2;
  CHECK(cell.open(cfg.hand.max_opening).accepted);
  CHECK(cell.move_to(gx, gy, 0.15, w).accepted && cell.wait(10));
  CHECK(cell.guarded_move_down(0.125, 0.05).accepted && cell.wait(10));
  CHECK(cell.status().arm.reason == "proximity");
  CHECK(cell.close(cfg.limits.grip_force_default).accepted && cell.wait(5));
  CHECK(cell.status().gripper.reason == "holding");
  CHECK(cell.move_to(gx, gy, 0.25, w).accepted && cell.wait(10));
  CHECK(cell.status().grasp && cell.parts_in_hand() == std::vector<int>{0});
  CHECK(cell.census()[static_cast<std::size_t>(Location::Hand)] == 1);

  // Refusals carry a reason and change nothing.
  const CommandReply r = cell.move_to(2.0, 0.5, 0.3, 0.0);
  CHECK(!r.accepted && r.reason.find("x = ") != std::string::npos);
  CHECK(!cell.move_to(NAN, 0.5, 0.3, 0.0).accepted);
  CHECK(!cell.guarded_move({0.0, 0.0, -0.5}, 0.1, 0.05).accepted);  // not a unit vector
  CHECK(!cell.close(1e3).accepted);

  // Bad configuration throws ConfigError naming the input.
  bool threw = false;
  try {
    part_type_from_string("piston");
  } catch (const holdsite::ConfigError& e) {
    threw = std::string(e.what()).find("piston") != std::string::npos;
  }
  CHECK(threw);
  threw = false;
  try {
    cell.load(0, {{PartType::Yoke, -1}});
  } catch (const holdsite::ConfigError&) {
    threw = true;
  }
  CHECK(threw);

  if (!check_failures()) std::printf("sim cell: all checks passed\n");
  return check_summary();
}
