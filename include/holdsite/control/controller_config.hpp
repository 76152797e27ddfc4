// The controller's configuration: one struct per cell.toml table, the parser of that file and
// its description (the key table in src/control/config.cpp is the one source of the keys, their
// defaults and their documentation).
#pragma once

#include <array>
#include <cstdint>
#include <string>

#include "holdsite/control/camera_model.hpp"
#include "holdsite/control/executive.hpp"
#include "holdsite/control/vision_task.hpp"
#include "holdsite/vision/detector_config.hpp"
#include "holdsite/vision/failure_memory.hpp"
#include "holdsite/vision/proposer.hpp"
#include "holdsite/vision/rescore.hpp"

namespace holdsite {

// What the controller knows of the cell (cell.toml [cell]); defaults: the simulated cell.
struct CellGeometry {
  std::array<std::array<double, 2>, 2> bin_center{{{0.35, 0.35}, {0.85, 0.35}}};  // m, floor centres
  double floor_z = 0.02;       // m: top of the bins' floors
  double bin_size = 0.36;      // m: side of the square floor
  // m: release poses; 9 cm over the site, so a rod held across its middle drops little and one
  // hanging from its end touches the site first (the descent stops there and lets go)
  std::array<std::array<double, 3>, 2> receive{{{0.35, 0.78, 0.13}, {0.85, 0.78, 0.13}}};
  std::array<double, 3> home{0.60, 0.50, 0.40};  // m
  double clear_margin = 0.03;  // m: the hand is clear of a view this far outside its footprint
  double site_margin = 0.03;   // m: holdsites farther than this outside the bin's floor are not tried
};

// How the arm moves (cell.toml [arm]). Speeds of MOVE are the robot's own limits.
struct ArmMotion {
  double approach_z = 0.25;      // m: height of the approach point on the line of sight
  double transit_z = 0.32;       // m: a held part is carried to its receiving site at least this high: a
                                 // rod held near one end hangs 15 cm below the fingers, and carried lower it
                                 // hits the bin's wall, which knocks it out (docs/results.md, "picking")
  double guarded_speed = 0.08;   // m/s along the line of sight
  double floor_clearance = 0.004;// m: the guarded move stops this far above the floor at most
  double open_width = 0.030;     // m: jaw opening for a grasp
  double grasp_depth = 0.004;    // m: after the proximity trip, go on down this far before closing: the
                                 // trip leaves the fingertips only 8 mm down a 12 mm shaft (docs/results.md)
  double grip_force = 60.0;      // N per finger: the hand's rated maximum (40 N gave a lower p1 on 3 of
                                 // 4 paired sessions: docs/results.md, "picking")
  double wrist_plane_dz = 0.03;  // m above the floor: plane on which image angles become wrist angles
  double held_min_gap = 0.0;     // m: if > 0, jaws stopped at least this far apart after the lift also
                                 // count as holding (finger encoders); 0: the grasp sensor alone
  double carry_min_gap = 0.004;  // m: while a part is carried, jaws held at least this far apart by the grip
                                 // also count as holding it (the grasp beam can miss a part that swung)
  double gripper_timeout = 1.0;  // s: an OPEN or CLOSE that has not finished by then counts as finished
};

struct CalibrationConfig {
  CalibrationTarget target;        // centre per bin is filled from CellGeometry::bin_center
  // Both planes above the pile (the target is placed over a loaded bin): lines of sight are
  // extrapolated below z_low, exactly for a straight ray.
  double z_low = 0.10;             // m, robot frame: lower target plane (bin floor + 80 mm)
  double z_high = 0.20;            // m, robot frame: upper target plane (bin floor + 180 mm)
};

struct ControllerConfig {
  DetectorConfig detector;
  ProposerMethod vision_method = ProposerMethod::Pj;  // [detector] method
  RescoreConfig rescore;             // [rescore]: re-rank the proposer's candidates with a matched filter
  FailureMemoryConfig memory;
  CpuConfig cpu;
  ExecutiveConfig executive;
  CellGeometry cell;
  ArmMotion arm;
  CalibrationConfig calibration;
  int image_width = 128, image_height = 128;  // pixels
  int max_attempts = 3;                       // per image (the paper: 3)
  std::int64_t max_session_utime = 3'600'000'000;  // µs of simulated time: give up after this
  double cell_timeout = 2.0;  // s of wall time without a message from the cell: reported lost (health only)
  // The one check of a whole configuration (every part's own validate, then how the parts fit
  // together); throws ConfigError naming the key.
  void validate() const;
};

// Parses the controller's TOML file (one table per struct above: [detector], [memory], [cpu],
// [executive], [cell], [arm], [calibration], [session]); unknown keys and bad values throw
// ConfigError naming the key and `source`. Only the TOML the keys need: numbers, booleans,
// strings, arrays of numbers, # comments.
ControllerConfig parse_controller_config(const std::string& toml_text, const std::string& source = "config");
// Every key with its default and meaning, as TOML (holdsited --print-config, docs/cli.md).
std::string describe_controller_config();

}  // namespace holdsite
