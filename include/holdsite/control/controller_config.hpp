// The controller's configuration: one struct per cell.toml table, the parser of that file and
// its description (the key table in src/control/config.cpp is the one source of the keys, their
// defaults and their documentation).
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include "holdsite/control/camera_model.hpp"
#include "holdsite/control/executive.hpp"
#include "holdsite/control/external_vision.hpp"
#include "holdsite/control/vision_task.hpp"
#include "holdsite/camera_kind.hpp"
#include "holdsite/models.hpp"
#include "holdsite/robot_spec.hpp"
#include "holdsite/vision/detector_config.hpp"
#include "holdsite/vision/failure_memory.hpp"
#include "holdsite/vision/proposer.hpp"
#include "holdsite/vision/rescore.hpp"

namespace holdsite {

// One struct per cell.toml table. What each key means, its unit and its default: the key table
// (src/control/config.cpp; `holdsited --print-config`, docs/cli.md). The comments here say only
// why a default is what it is.

// [cell]: what the controller knows of the cell; defaults: the simulated cell.
struct CellGeometry {
  std::array<std::array<double, 2>, 2> bin_center{{{0.35, 0.35}, {0.85, 0.35}}};
  double floor_z = 0.02;
  double bin_size = 0.36;
  // 9 cm over the site, so a rod held across its middle drops little and one hanging from its end
  // touches the site first (the descent stops there and lets go).
  std::array<std::array<double, 3>, 2> receive{{{0.35, 0.78, 0.13}, {0.85, 0.78, 0.13}}};
  std::array<double, 3> home{0.60, 0.66, 0.40};
  double clear_margin = 0.03;
  double site_margin = 0.03;
  // The bins' walls as built (docs/sim.md): the reach model keeps the hand off them.
  double wall_height = 0.10;
  double wall_slope_deg = 30.0;
  // Two layers of rods: a part lying there, or on one other, is still within the fingers' reach.
  double reach_allowance = 0.03;
  // The seam where a wall meets the floor: dark wall foot beside lit floor, a bar to the PJ filter
  // wherever the floor is brighter than the shadowed foot. A holdsite whose bar runs along a wall
  // (within kSeamAngleDeg) this close to the wall's foot, either side, is the seam, not a part.
  double seam_band = 0.015;
  // Only a site whose M is below this many [detector] T can be the seam.
  double seam_below_t = 2.5;
  // Sites this close to the floor's edge, or beyond it up a wall, are tried after the image's
  // others (Cycle::defer_edge_sites).
  double edge_last = 0.015;
};

// [arm]: how the arm moves. Speeds of MOVE are the robot's own limits.
struct ArmMotion {
  // The hand on the Z ram (models::kHands); setting it sets hand_opening, open_width, grip_force,
  // finger_size and palm_size from its model, unless the file sets those too. The cell publishes
  // its own: a session whose cell has another hand is refused.
  std::string hand = "pj";
  bool vacuum() const { return hand == models::kHandVacuum.name; }
  // "both": the jaws and the cup on the tool changer (models::kChangerTools); the keys the hand
  // stands for are the jaws', the cup's come from its model when it is mounted (Cycle).
  // (The Cycle keeps each tool's copy, hand naming the tool; tool_changer stays set in both.)
  bool tool_changer = false;
  bool both() const { return tool_changer; }
  double approach_z = 0.25;
  // A rod held near one end hangs 15 cm below the fingers; carried lower it hits the bin's wall,
  // which knocks it out (docs/results.md, "picking").
  double transit_z = 0.32;
  double guarded_speed = 0.08;
  double floor_clearance = 0.004;
  // The hand's own maximum opening (the cell's hand.max_opening): open_width may not exceed it,
  // or every OPEN is refused by the robot.
  double hand_opening = robot_spec::kMaxOpening;
  double open_width = 0.030;
  // The proximity trip leaves the fingertips only 8 mm down a 12 mm shaft (docs/results.md).
  double grasp_depth = 0.004;
  // The hand's rated maximum (40 N gave a lower p1 on 3 of 4 paired sessions: docs/results.md, "picking").
  double grip_force = robot_spec::kGripForceMax;
  double wrist_plane_dz = 0.03;
  double held_min_gap = 0.0;     // 0: the grasp sensor alone decides
  // Jaws that a lift of 20 cm has not let close any further are still closed on the part, even
  // when its grasp beam is dark (seen: a rod held at an angle, carried HOME and out of the session
  // as an empty grasp). A part that slips out lets the grip close on: the gap shrinks.
  double held_gap_tolerance = 0.001;  // 0: off
  // The grasp beam can miss a part that swung in the pads.
  double carry_min_gap = 0.004;
  double gripper_timeout = 1.0;
  // The jaws' angle at the release pose, modulo 90° (the square plate's symmetry), the nearest
  // to the carry's: 45° lays a long part held across its shaft along the plate's diagonal.
  double release_wrist_deg = 45.0;
  // The jaws: a held part that touches the site 5 cm or more above the release pose (a rod
  // held near one end hangs nearly upright from the pads) is laid down before the jaws open: the
  // hand drags its foot back, then moves across while it lowers to the release pose, so the part
  // pivots in the pads and lands lying, not toppling from upright (docs/architecture.md, the arm
  // task). false: open where it touched.
  bool lay_down = true;
  // The hand as built (docs/sim.md, "Robot"), for the reach model; the workspace envelope is the
  // robot's own (robot_spec.hpp), not a setting.
  std::array<double, 3> finger_size{0.008, 0.016, 0.045};  // thickness, width, length
  std::array<double, 2> palm_size{0.06, 0.03};             // along, across the closing direction
};

// [calibration]
struct CalibrationConfig {
  CalibrationTarget target;  // centre per bin is filled from CellGeometry::bin_center
  // The hand holds the target at both planes over each bin (on the empty cell: holdsite
  // calibrate, or before the parts drop); lines of sight are extrapolated below z_low, exactly
  // for a straight ray.
  double z_low = 0.10;   // bin floor + 80 mm
  double z_high = 0.20;  // bin floor + 180 mm
  // The sim's bracket (sim::Cell::calibration_target_mount): the plate hangs 0.30 m towards -y of
  // the hand, out of the camera's view, its top 0.08 m below the fingertips.
  std::array<double, 3> mount{0.0, -0.30, -0.08};
  std::string file;  // "" : calibrate at start-up
};

// [tools]: with [arm] hand = "both", which tool each attempt uses (tool_chooser.hpp).
struct ToolsConfig {
  // Beta(successes, failures) priors of each tool's success rate. The jaws': uniform. The cup's:
  // a mean of 1/3, worth three attempts: on its own it removed 24 of 240 cylinders (docs/results.md,
  // issue 17 part 2), and with a uniform prior it was tried after the jaws' first failure in a bin
  // of rods (5 of 74 attempts on seed 3101, none removing a rod). With these, three failures of the
  // jaws from the start make the untried cup worth its change (docs/sim.md, "Both tools").
  std::array<double, 2> prior_pj{1.0, 1.0};
  std::array<double, 2> prior_vacuum{1.0, 2.0};
  // An attempt's time without a change: measured 6.7-7.1 s (sim seconds per attempt, rod sessions
  // of seeds 3100-3102 with both tools).
  double attempt_seconds = 7.0;
  // A change's cost: the changer's own 2.0 s (models::kToolChangeSeconds) and the way to the stand
  // at the robot's limits; measured 2.8-3.2 s from the last motion's end to the new tool locked
  // (docs/sim.md, "Both tools").
  double change_seconds = 3.0;
  // A tool whose rate has fallen below this is not tried alone (when the other has no site): a
  // tool that cannot pick the parts left (the jaws in a pile of cylinders: 0 of 751 on seed 3100)
  // would otherwise be tried image after image until the session's cap. With the Beta(1, 1)
  // prior: after 18 failures and no success.
  double min_rate = 0.05;
};

struct ControllerConfig {
  DetectorConfig detector;                            // [detector]
  ProposerMethod vision_method = ProposerMethod::Pj;  // [detector] method
  RescoreConfig rescore;                              // [rescore]
  ExternalVisionConfig external;                      // [vision]: source, external_budget_seconds
  FailureMemoryConfig memory;                         // [memory]
  CpuConfig cpu;                                      // [cpu]
  ExecutiveConfig executive;                          // [executive]
  CellGeometry cell;
  ArmMotion arm;
  ToolsConfig tools;
  CalibrationConfig calibration;
  // [camera] kind: what the cell's bin cameras give; the PJ filter reads depth as height
  // (depth.hpp), the rest of the controller is the same.
  CameraKind camera_kind = CameraKind::Intensity;
  // The side of the cell's cameras' square fields, m: the sim's camera.field, which the Python
  // harness and holdsite-sim --field are given from here. The controller's own view of a bin is
  // its calibration's; it reads this for nothing else.
  double camera_field = 0.36;
  // [session]
  int image_width = 128, image_height = 128;  // the cell's cameras (sim/cell.hpp CameraParams)
  int max_attempts = 3;  // the paper: 3
  // m: an image's next attempt goes first to a holdsite this far from its failed ones (0: the list's
  // order). Off by default: on the tuning seeds it did not raise within three (docs/results.md).
  double retry_distance = 0.0;
  std::int64_t max_session_utime = 3'600'000'000;  // µs (max_sim_seconds)
  double cell_timeout = 2.0;  // wall-clock health only: a silent cell is reported, never commanded
  // The one check of a whole configuration (every part's own validate, then how the parts fit
  // together); throws ConfigError naming the key.
  void validate() const;
};

// Parses the controller's TOML file (one table per struct above: [detector], [memory], [cpu],
// [executive], [cell], [arm], [calibration], [session]); unknown keys and bad values throw
// ConfigError naming the key and `source`. Only the TOML the keys need: numbers, booleans,
// strings, arrays of numbers, # comments.
ControllerConfig parse_controller_config(const std::string& toml_text, const std::string& source = "config");
// Every key with its default and meaning, as TOML (holdsited --print-config; docs/cli.md's block
// is generated from it by `python -m holdsite.config --docs`).
std::string describe_controller_config();

// The key table, for other languages (_core.config_keys(): python/holdsite/config.py, the
// DetectorConfig binding) and the docs: one row per key, in the order of describe_controller_config().
enum class ConfigType { Int, Double, Bool, String, Vec2, Vec3 };
const char* to_string(ConfigType t);  // "int", "float", "bool", "str", "vec2", "vec3"
struct ConfigKeyInfo {
  std::string table, name;
  ConfigType type;
  std::string default_toml;  // the default, as TOML
  std::string doc;
  std::string field;         // the ControllerConfig member it sets, e.g. "detector.window.W"
  // The documented range, checked whenever the key is set: `range` as the docs write it;
  // numbers: min..max per component (one for a scalar), an end open where min_open/max_open;
  // strings with a fixed set of values: `choices`.
  std::string range;
  bool has_range = false;
  std::vector<double> min, max;
  bool min_open = false, max_open = false;
  std::vector<std::string> choices;
};
std::vector<ConfigKeyInfo> controller_config_keys();
// The value `c` holds for [table] name, as TOML (what a configuration resolves to once the
// hand's defaults and the file's own keys are applied). Throws ConfigError for an unknown key.
std::string config_key_value(const ControllerConfig& c, const std::string& table, const std::string& name);

// A value as the parser reads it from TOML (a number, boolean, string or array of numbers).
struct ConfigValue {
  ConfigType type = ConfigType::Double;  // Double for any number (is_int: written without . or e)
  double num = 0;
  bool boolean = false;
  std::string str;
  std::vector<double> vec;               // type Vec3 for an array of any length
  bool is_int = false;
};
// Sets [table] name of `c` as the parser does: the value is checked against the key's type and
// converted by the key's own setter. Throws ConfigError naming the key (prefixed with `where`).
// The caller validates the whole configuration once it is complete (ControllerConfig::validate).
void set_config_key(ControllerConfig& c, const std::string& table, const std::string& name, const ConfigValue& v,
                    const std::string& where = "");

}  // namespace holdsite
