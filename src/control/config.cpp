// The controller's TOML file: one table of documented keys per configuration struct. The key
// table below is the single source of the keys, their defaults (a default-constructed
// ControllerConfig) and their documentation (describe_controller_config, docs/cli.md).
#include <algorithm>
#include <array>
#include <cctype>
#include <cstdio>
#include <cmath>
#include <functional>
#include <map>
#include <sstream>

#include "holdsite/control/controller_config.hpp"
#include "holdsite/error.hpp"
#include "holdsite/models.hpp"
#include "holdsite/robot_spec.hpp"
#include "holdsite/vision/orientation.hpp"
#include "holdsite/vision/peaks.hpp"
#include "holdsite/units.hpp"

namespace holdsite {
namespace {

using Type = ConfigType;
using Value = ConfigValue;

// A key's documented range, checked whenever the key is set (set_key): a number (each item of an
// array, against its own component's limits) within lo..hi, an end open where lo_open/hi_open;
// a string one of `choices` ("a|b|c"; null: any). `why` says where a limit comes from (the hand,
// the robot's envelope, memory), for the docs and the error.
struct Range {
  std::array<double, 3> lo{-HUGE_VAL, -HUGE_VAL, -HUGE_VAL}, hi{HUGE_VAL, HUGE_VAL, HUGE_VAL};
  bool lo_open = false, hi_open = false;
  const char* why = "";
  const char* choices = nullptr;
  bool given = false;  // false: no range was written in the table (tests/cli/test_config_keys.py refuses that)
};

Range closed(double lo, double hi, const char* why = "") {
  Range r;
  r.lo = {lo, lo, lo}, r.hi = {hi, hi, hi}, r.why = why, r.given = true;
  return r;
}
Range above(double lo, double hi, const char* why = "") {  // (lo, hi]
  Range r = closed(lo, hi, why);
  r.lo_open = true;
  return r;
}
Range below(double lo, double hi, const char* why = "") {  // [lo, hi)
  Range r = closed(lo, hi, why);
  r.hi_open = true;
  return r;
}
Range one_of(const char* choices) {
  Range r;
  r.choices = choices, r.given = true;
  return r;
}
Range any_text(const char* why) {
  Range r;
  r.why = why, r.given = true;
  return r;
}
Range flag() {
  Range r;
  r.given = true;
  return r;
}
// Inside the robot's envelope (x, y, z), or its x and y for a Vec2.
Range envelope() {
  Range r;
  for (int i = 0; i < 3; ++i) r.lo[i] = robot_spec::kEnvelopeLo[i], r.hi[i] = robot_spec::kEnvelopeHi[i];
  r.why = "the robot's envelope", r.given = true;
  return r;
}
Range envelope_z(const char* why = "the robot's envelope in z") {
  return closed(robot_spec::kEnvelopeLo[2], robot_spec::kEnvelopeHi[2], why);
}

struct Key {
  const char* table;
  const char* name;
  Type type;
  const char* doc;
  const char* field;  // the ControllerConfig member it sets
  std::function<void(ControllerConfig&, const Value&)> set;
  std::function<std::string(const ControllerConfig&)> get;
  Range range{};  // last, so that a row written without one still compiles (and its test fails)
};

std::string num(double v) {
  std::ostringstream o;
  o.precision(10);
  o << v;
  std::string s = o.str();
  if (s.find_first_of(".eE") == std::string::npos && s.find("inf") == std::string::npos) s += ".0";
  return s;
}
std::string vec(const double* v, int n) {
  std::string s = "[";
  for (int i = 0; i < n; ++i) s += (i ? ", " : "") + num(v[i]);
  return s + "]";
}

// "a, b,c" -> {"a", "b", "c"}: a list of names in one TOML string (the parser's arrays hold numbers).
std::vector<std::string> split_names(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    std::size_t a = 0, b = item.size();
    while (a < b && std::isspace(static_cast<unsigned char>(item[a]))) ++a;
    while (b > a && std::isspace(static_cast<unsigned char>(item[b - 1]))) --b;
    if (b > a) out.push_back(item.substr(a, b - a));
  }
  return out;
}
std::string join_names(const std::vector<std::string>& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "" : ",") + n;
  return s;
}

// [arm] hand: the model's numbers for the keys it stands for.
// The holdsite filter follows the hand unless the file names one (the parser sets [arm] hand
// first): the cup's for the cup, the jaws' for jaws; a baseline stays.
void apply_hand(ControllerConfig& c, const std::string& name) {
  // "both": the keys the hand stands for are the mounted-first tool's (the jaws), the filter the
  // jaws' (the cup's runs beside it, VisionTask).
  const bool both = name == models::kBothHands;
  const models::HandModel* h = models::find_hand(both ? models::kChangerTools[0]->name : name);
  if (!h) throw ConfigError("arm.hand = \"" + name + "\": unknown hand; expected one of " + models::hand_names() + ", " + models::kBothHands);
  const bool cup = h->kind == models::HandKind::Vacuum;
  if (c.vision_method == (cup ? ProposerMethod::Pj : ProposerMethod::Cup)) c.vision_method = cup ? ProposerMethod::Cup : ProposerMethod::Pj;
  c.arm.hand = both ? models::kBothHands : h->name;
  c.arm.tool_changer = both;
  c.arm.hand_opening = h->max_opening;
  c.arm.open_width = h->open_width;
  if (h->grip_force > 0) c.arm.grip_force = h->grip_force;
  c.arm.finger_size = {h->finger_thickness, h->finger_width, h->length};
  c.arm.palm_size = {h->palm_length, h->palm_width};
}

double strongest_grip() {
  double f = 0;
  for (const models::HandModel* h : models::kHands) f = std::max(f, h->grip_force_max);
  return f;
}

#define D(field) #field, [](ControllerConfig& c, const Value& v) { c.field = v.num; }, [](const ControllerConfig& c) { return num(c.field); }
#define I(field) \
  #field, [](ControllerConfig& c, const Value& v) { c.field = static_cast<int>(v.num); }, [](const ControllerConfig& c) { return std::to_string(c.field); }
#define B(field) \
  #field, [](ControllerConfig& c, const Value& v) { c.field = v.boolean; }, [](const ControllerConfig& c) { return std::string(c.field ? "true" : "false"); }
#define V2(field) \
  #field, [](ControllerConfig& c, const Value& v) { c.field = {v.vec[0], v.vec[1]}; }, [](const ControllerConfig& c) { return vec(c.field.data(), 2); }
#define V3(field)                                                                                                    \
  #field, [](ControllerConfig& c, const Value& v) { c.field = {v.vec[0], v.vec[1], v.vec[2]}; }, [](const ControllerConfig& c) { \
    return vec(c.field.data(), 3);                                                                                   \
  }

const std::vector<Key>& keys() {
  static const std::vector<Key> k = {
      {"detector", "W", Type::Int, "PJ window width across the jaws, pixels (odd)", I(detector.window.W), closed(1, 4095, "odd")},
      {"detector", "Lm", Type::Int, "length of each minus band (where a jaw goes down), pixels", I(detector.window.Lm), closed(1, 4095)},
      {"detector", "Lp", Type::Int, "length of the plus band (the part between the jaws), pixels (odd)", I(detector.window.Lp), closed(1, 4095, "odd")},
      {"detector", "S", Type::Int, "holdsites kept per image at most", I(detector.S), closed(1, PeakList::kMaxS, "the ordered list's capacity")},
      {"detector", "T", Type::Double, "threshold on M = R0 + R90: gray levels (8-bit), mm (16-bit depth); none above it: the bin is empty", D(detector.T), above(0, 1e6, "M is at most 2 x 255 gray levels, or 2 x 65535 counts x depth_mm_per_count mm")},
      {"detector", "depth_mm_per_count", Type::Double,
       "16-bit depth images: mm per count, so that T and the magnitudes are mm there (a PNG's own depth_mm_per_count "
       "text chunk overrides it in holdsite detect)",
       D(detector.depth_mm_per_count), above(0, 10)},
      {"detector", "D", Type::Double, "minimum distance between holdsites, pixels", D(detector.D), closed(0, robot_spec::kMaxImageSide, "the largest image side")},
      {"detector", "stride", Type::Int, "filter output sampling step, pixels (2: the paper's half resolution)", I(detector.stride), closed(1, 16)},
      {"detector", "method", Type::String,
       "vision strategy: \"pj\" (the jaws' matched filter), \"cup\" (the vacuum cup's flat-patch filter, cup_*), or the "
       "baselines \"blind\" (random site and angle) and \"brightest\" (brightest spot, angle from the local gradient); "
       "follows [arm] hand unless set (\"cup\" for \"vacuum\", else \"pj\"); the jaws' filter with the cup, or the "
       "cup's with jaws, is refused",
       "vision_method",
       [](ControllerConfig& c, const Value& v) { c.vision_method = proposer_method_from_string(v.str); },
       [](const ControllerConfig& c) { return "\"" + std::string(to_string(c.vision_method)) + "\""; }, one_of("pj|cup|blind|brightest")},
      {"detector", "angle_method", Type::String,
       "\"harmonic\" (the window's own second angular harmonic), \"paper\" (4 filters, Eqs. 18-19) or \"steerable\"",
       "detector.angle_method",
       [](ControllerConfig& c, const Value& v) { c.detector.angle_method = angle_method_from_string(v.str.c_str()); },
       [](const ControllerConfig& c) { return "\"" + std::string(to_string(c.detector.angle_method)) + "\""; }, one_of("harmonic|paper|steerable")},
      {"detector", "rank", Type::String,
       "\"clearance\" (the candidates re-ranked by their worse jaw band at the estimated angle) or \"magnitude\" "
       "(the paper's list, ranked by M)",
       "detector.rank",
       [](ControllerConfig& c, const Value& v) { c.detector.rank = rank_from_string(v.str.c_str()); },
       [](const ControllerConfig& c) { return "\"" + std::string(to_string(c.detector.rank)) + "\""; }, one_of("clearance|magnitude")},
      {"detector", "candidates", Type::Int, "rank = \"clearance\": the first max(S, candidates) peaks of the ordered list are re-ranked (1..64)",
       I(detector.candidates), closed(1, PeakList::kMaxS, "the ordered list's capacity")},
      {"detector", "footprint_check", Type::Bool,
       "rank = \"clearance\": a candidate where either finger's footprint (the hand's fingers at open_width, at its angle) "
       "holds anything higher than the fingertips' depth at the proximity trip below its centre's surface (intensity: brighter "
       "than that depth's fall-off) ranks after every clear one",
       B(detector.footprint_check), flag()},
      {"detector", "footprint_margin", Type::Double,
       "the footprint check: how far below the fingertips' depth the footprints must be clear (< 0: that far above), mm",
       D(detector.footprint_margin), closed(-100, 100)},
      {"detector", "cup_lip", Type::Int,
       "method = \"cup\": the lip's square side, pixels, 3 x an odd block side (holdsite design-filter --hand vacuum; "
       "9: the 30 mm lip at 2.8 mm a pixel)",
       I(detector.cup.window.lip), closed(3, 765, "3 x an odd block side of at most 255 pixels")},
      {"detector", "cup_max_spread", Type::Int,
       "method = \"cup\": a patch is refused when its nine blocks' mean grey levels spread more than this (a hole or an "
       "edge under the lip)",
       I(detector.cup.window.max_spread), closed(0, 255, "grey levels")},
      {"detector", "cup_max_var", Type::Int, "method = \"cup\": a patch is refused when its grey variance exceeds this (no flat surface)",
       I(detector.cup.window.max_var), closed(0, 65025, "the variance of 8-bit grey levels")},
      {"detector", "cup_T", Type::Double,
       "method = \"cup\": threshold on a patch's worst block's mean grey level; none above it, inhibited by the failure memory or not: the bin is empty",
       D(detector.cup.T), above(0, 255, "grey levels")},
      {"detector", "cup_part_length", Type::Double,
       "method = \"cup\": the part's length along its top line, pixels: the cup is aimed half of it from the one end seen "
       "when the other runs under another part (holdsite design-filter --hand vacuum)",
       D(detector.cup.part_length), closed(1, 8192, "pixels")},
      {"detector", "cup_max_slope", Type::Double,
       "method = \"cup\": a site whose brightness changes faster than this across the lip (natural log a pixel: a surface "
       "tilted beyond the bellows under the image model's exp(-3 d / c_w)) is not proposed (holdsite design-filter --hand vacuum)",
       D(detector.cup.max_slope), above(0, 1, "natural log of grey a pixel")},
      {"detector", "cup_face_T", Type::Double,
       "method = \"cup\": a top seen shorter than the part with both ends clean (an end face: a standing cylinder's, or a "
       "steep one's raised end, which the pile's top layer renders level) is proposed only when its worst block's mean grey "
       "level reaches this: the face's shading turned as far as the bellows follow (holdsite design-filter --hand vacuum)",
       D(detector.cup.face_T), above(0, 255, "grey levels")},
      {"rescore", "filter", Type::String,
       "\"designed\": filters designed from the part and hand models for rescore.parts, rendered at start-up at the "
       "calibrated scale; \"none\": no rescoring, the PJ order goes to the arm; else a filter file of holdsite "
       "design-filter / holdsite train (JSON)",
       "rescore.filter",
       [](ControllerConfig& c, const Value& v) { c.rescore.filter = v.str; },
       [](const ControllerConfig& c) { return "\"" + c.rescore.filter + "\""; }, any_text("\"designed\", \"none\", or a filter file (JSON)")},
      {"rescore", "parts", Type::String,
       "part types in the bins, comma-separated (connecting_rod, yoke, cylinder): one designed filter each, a candidate "
       "scored by the best of them",
       "rescore.parts", [](ControllerConfig& c, const Value& v) { c.rescore.parts = split_names(v.str); },
       [](const ControllerConfig& c) { return "\"" + join_names(c.rescore.parts) + "\""; }, any_text("names of the part models, comma-separated")},
      {"rescore", "candidates", Type::Int, "PJ candidates the filter re-ranks (the detector keeps this many instead of S), 1..16",
       I(rescore.candidates), closed(1, 16)},
      {"rescore", "score", Type::String, "\"file\" (the filter file's), \"ncc\" (normalised correlation) or \"mf\" (filter output)",
       "rescore.score",
       [](ControllerConfig& c, const Value& v) {
         // "file" is no score of its own: the filter file's is used.
         if (v.str == "file") return c.rescore.score.reset();
         if (v.str != "ncc" && v.str != "mf")
           throw ConfigError("rescore.score must be \"file\", \"ncc\" or \"mf\", got \"" + v.str + "\"");
         c.rescore.score = rescore_score_from_string(v.str);
       },
       [](const ControllerConfig& c) { return "\"" + std::string(c.rescore.score ? to_string(*c.rescore.score) : "file") + "\""; }, one_of("file|ncc|mf")},
      {"rescore", "pj_sizes", Type::Bool, "take the PJ window (W, Lm, Lp) from the filter file too", B(rescore.pj_sizes), flag()},
      {"rescore", "jaw_clearance", Type::Double,
       "depth camera, designed filters: a candidate whose either jaw band rises to within this of its plus band's mean height "
       "ranks after every clear one (a finger would land there); 0: off, mm",
       D(rescore.jaw_clearance), closed(0, 100)},
      {"rescore", "section_length", Type::Double,
       "depth camera, designed filters: a candidate whose section does not go on straight this far along it, centred (a "
       "rod's shaft does, the side of its end ring turns away), ranks after every one that does; 0: off, mm",
       D(rescore.section_length), closed(0, 200)},
      {"rescore", "section_drop", Type::Double,
       "depth camera, section check: how far the section's height may fall below the plus band's mean and still go on, mm",
       D(rescore.section_drop), closed(0, 100)},
      {"rescore", "veto_wide", Type::Bool,
       "both tools, designed filters: a jaw candidate that scores best against a part wider than the jaws' opening (a "
       "cylinder) is left to the cup (docs/vision.md, rescoring)", B(rescore.veto_wide), flag()},
      {"memory", "radius", Type::Double, "a failed site inhibits this disc, pixels", D(memory.radius), closed(0, robot_spec::kMaxImageSide, "the largest image side")},
      {"memory", "images", Type::Int, "for this many images of its bin (K)", I(memory.images), closed(0, 1000000)},
      {"memory", "max_failures", Type::Int, "failures after which a site stays inhibited (n)", I(memory.max_failures), closed(1, 1000000)},
      {"memory", "capacity", Type::Int, "sites remembered per bin", I(memory.capacity), closed(1, 4096)},
      {"vision", "source", Type::String,
       "where each bin frame's holdsites come from: \"internal\" (the [detector] method, in the controller) or "
       "\"external\" (a node on the bus answers every frame on HOLDSITE_EXT_VISION_A/B: holdsite.vision_node, docs/external.md)",
       "external.enabled",
       [](ControllerConfig& c, const Value& v) {
         if (v.str != "internal" && v.str != "external")
           throw ConfigError("vision.source must be \"internal\" or \"external\", got \"" + v.str + "\"");
         c.external.enabled = v.str == "external";
       },
       [](const ControllerConfig& c) { return std::string(c.external.enabled ? "\"external\"" : "\"internal\""); },
       one_of("internal|external")},
      {"vision", "external_budget_seconds", Type::Double,
       "external source: wall-clock s the controller waits for the node's answer to a frame (the cell's clock is held "
       "meanwhile); past it the frame is skipped and a new one taken",
       D(external.budget_seconds), above(0, 600, "ten minutes a frame")},
      {"cpu", "model", Type::String, "vision cost on the simulated clock: \"ops\" (operations x ns_per_op), \"measured\" (CPU time), \"lsi2\"",
       "cpu.model",
       [](ControllerConfig& c, const Value& v) { c.cpu.model = cpu_model_from_string(v.str); },
       [](const ControllerConfig& c) { return "\"" + std::string(to_string(c.cpu.model)) + "\""; }, one_of("ops|measured|lsi2")},
      {"cpu", "ns_per_op", Type::Double, "ops model: simulated ns per detector operation (0: free vision)", D(cpu.ns_per_op), closed(0, 1e5, "100 us an operation: 4 times the LSI-2's, a 128x128 frame about 20 s")},
      {"cpu", "measured_scale", Type::Double, "measured model: simulated s per measured CPU s", D(cpu.measured_scale), closed(0, 1e4)},
      {"cpu", "lsi2_frame_seconds", Type::Double, "lsi2 model: cost of the 128x128 reference frame, s", D(cpu.lsi2_frame_seconds), above(0, 600, "10 minutes a frame")},
      {"executive", "idle_grant_seconds", Type::Double, "advance granted to the cell when no task runs (stops at the next event), s",
       "executive.idle_grant_utime",
       [](ControllerConfig& c, const Value& v) { c.executive.idle_grant_utime = seconds_to_utime(v.num); },
       [](const ControllerConfig& c) { return num(utime_to_seconds(c.executive.idle_grant_utime)); }, closed(1e-3, 3600, "at least one 1 ms cell step")},
      {"executive", "max_slice_seconds", Type::Double,
       "most of a vision slice charged before the arm is re-checked (a longer slice is paid in such quanta; 0: whole slices), s",
       "executive.max_slice_utime",
       [](ControllerConfig& c, const Value& v) {
         if (!(v.num >= 0.0 && v.num <= 60.0)) throw ConfigError("executive.max_slice_seconds must be in 0..60 s, got " + num(v.num));
         c.executive.max_slice_utime = seconds_to_utime(v.num);
       },
       [](const ControllerConfig& c) { return num(utime_to_seconds(c.executive.max_slice_utime)); }, closed(0, 60)},
      {"cell", "bin_a_center", Type::Vec2, "bin A floor centre (x, y), m, robot frame", V2(cell.bin_center[0]), envelope()},
      {"cell", "bin_b_center", Type::Vec2, "bin B floor centre (x, y), m, robot frame", V2(cell.bin_center[1]), envelope()},
      {"cell", "floor_z", Type::Double, "top of the bins' floors, m, robot frame", D(cell.floor_z), closed(0, robot_spec::kEnvelopeHi[2], "below the envelope's top")},
      {"cell", "bin_size", Type::Double, "side of a bin's square floor, m", D(cell.bin_size), closed(0.05, 1.0)},
      {"cell", "receive_a", Type::Vec3, "release pose over bin A's receiving site (x, y, z), m", V3(cell.receive[0]), envelope()},
      {"cell", "receive_b", Type::Vec3, "release pose over bin B's receiving site (x, y, z), m", V3(cell.receive[1]), envelope()},
      {"cell", "home", Type::Vec3, "HOME pose between the bins, clear of both views (x, y, z), m", V3(cell.home), envelope()},
      {"cell", "clear_margin", Type::Double, "the hand is clear of a camera's view this far outside its footprint, m", D(cell.clear_margin), closed(0, 0.5)},
      {"cell", "seam_band", Type::Double,
       "a holdsite whose bar runs along a wall (within 30 degrees) and whose point on the floor lies within this of that wall's foot, "
       "either side, or at any angle within this + 5 mm of two walls' feet (a corner), is the seam between floor and wall, not a part: "
       "not tried, remembered, counted as outside the bin; 0: off, m",
       D(cell.seam_band), closed(0, 0.1)},
      {"cell", "seam_below_t", Type::Double,
       "only a holdsite whose M is below this many [detector] T can be the seam (the seam's contrast is lit floor against a "
       "wall's shadowed foot; a brighter bar there is a part)", D(cell.seam_below_t), closed(0, 1000)},
      {"cell", "edge_last", Type::Double,
       "holdsites whose point on the floor lies within this of the floor's edge, or beyond it up a wall, are tried after the image's "
       "others (a grasp there succeeds less often); 0: the list's order, m", D(cell.edge_last), closed(0, 0.2)},
      {"cell", "site_margin", Type::Double, "holdsites farther than this outside a bin's floor (over the rim) are not tried, m", D(cell.site_margin), closed(-0.5, 0.5, "negative: only holdsites this far inside the floor's edge")},
      {"cell", "wall_height", Type::Double, "height of a bin's walls above its floor (the controller's reach model), m", D(cell.wall_height), above(0, 0.5)},
      {"cell", "wall_slope_deg", Type::Double, "a bin's walls lean outwards this far from vertical, degrees", D(cell.wall_slope_deg), below(0, 80, "80 degrees: a wall that is nearly a floor")},
      {"cell", "reach_allowance", Type::Double, "a holdsite is unreachable when the fingertips cannot come this close to the bin's surface under it without a finger or the palm meeting a wall, m", D(cell.reach_allowance), closed(0, 0.5)},
      {"arm", "hand", Type::String,
       "the hand on the Z ram: \"pj\" (30 mm parallel jaw), \"pj-wide\" (95 mm jaws, for the cylinders) or \"vacuum\" "
       "(30 mm bellows suction cup; CLOSE is suction on, OPEN suction off); sets hand_opening, open_width, grip_force, "
       "finger_size and palm_size from its model unless the file sets them; \"both\": the pj jaws and the vacuum cup on a tool "
       "changer, each attempt's tool chosen by [tools] (the keys it sets are the jaws', the cup's come from its model); the cell's own "
       "hand must be the same",
       "arm.hand", [](ControllerConfig& c, const Value& v) { apply_hand(c, v.str); },
       [](const ControllerConfig& c) { return "\"" + c.arm.hand + "\""; }, one_of("pj|pj-wide|vacuum|both")},
      {"arm", "approach_z", Type::Double, "height of the approach point on a holdsite's line of sight, m", D(arm.approach_z), envelope_z()},
      {"arm", "transit_z", Type::Double, "a held part is carried to its receiving site at least this high, m", D(arm.transit_z), envelope_z()},
      {"arm", "guarded_speed", Type::Double, "speed of the guarded move down the line of sight, m/s", D(arm.guarded_speed), above(0, robot_spec::kGuardedSpeedMax, "the robot's guarded-speed limit")},
      {"arm", "floor_clearance", Type::Double, "the guarded move ends at most this far above the floor, m", D(arm.floor_clearance), closed(0, 0.05)},
      {"arm", "hand_opening", Type::Double, "the hand's maximum opening (the cell's hand.max_opening); open_width may not exceed it, m",
       D(arm.hand_opening), [] {
         Range r = closed(0.005, robot_spec::kWidestHand, "the widest hand a cell takes");
         r.lo_open = r.hi_open = true;
         return r;
       }()},
      {"arm", "open_width", Type::Double, "jaw opening for a grasp, m", D(arm.open_width), above(0, robot_spec::kWidestHand, "at most [arm] hand_opening, the hand's own maximum")},
      {"arm", "grasp_depth", Type::Double, "after the proximity trip the hand goes on down this far before closing, m", D(arm.grasp_depth), closed(0, 0.05)},
      {"arm", "grip_force", Type::Double, "closing force per finger, N (the vacuum cup: unused)", D(arm.grip_force), above(0, strongest_grip(), "the strongest hand's rated force; at most [arm] hand's")},
      {"arm", "wrist_plane_dz", Type::Double, "image angles become wrist angles on the plane this far above the floor, m", D(arm.wrist_plane_dz), closed(0, 0.3)},
      {"arm", "held_min_gap", Type::Double, "if > 0: jaws stopped at least this far apart after the lift also count as holding; 0: grasp sensor alone, m", D(arm.held_min_gap), below(0, robot_spec::kWidestHand, "below open_width")},
      {"arm", "held_gap_tolerance", Type::Double, "if > 0: jaws at least carry_min_gap apart after the lift and within this of their gap when the CLOSE finished also count as holding (the grip closes on when a part slips out); 0: off, m", D(arm.held_gap_tolerance), below(0, robot_spec::kWidestHand)},
      {"arm", "carry_min_gap", Type::Double, "while a part is carried, jaws held this far apart by the grip also count as holding it, m", D(arm.carry_min_gap), above(0, robot_spec::kWidestHand, "below open_width")},
      {"arm", "gripper_timeout", Type::Double, "an OPEN or CLOSE not finished by then counts as finished, s", D(arm.gripper_timeout), above(0, 60)},
      {"arm", "release_wrist_deg", Type::Double, "the jaws' angle at the release pose, degrees, modulo 90 (the nearest to the carry's): 45 lays a long part along the square site plate's diagonal, 0 square to its edges", D(arm.release_wrist_deg), closed(-90, 90)},
      {"arm", "lay_down", Type::Bool, "the jaws: a held part that touches the site 5 cm or more above the release pose (hanging from one end) is laid down, the hand moving across as it lowers, before the jaws open; false: opened where it touched", B(arm.lay_down), flag()},
      {"arm", "finger_size", Type::Vec3, "a finger's thickness (along the closing direction), width and length below the palm (the reach model), m", V3(arm.finger_size), above(0, 0.2)},
      {"arm", "palm_size", Type::Vec2, "the palm's length along the closing direction and width across it (the reach model), m", V2(arm.palm_size), above(0, 0.5)},
      {"calibration", "nx", Type::Int, "target dots along robot x", I(calibration.target.nx), closed(3, 50)},
      {"calibration", "ny", Type::Int, "target dots along robot y", I(calibration.target.ny), closed(3, 50)},
      {"calibration", "pitch", Type::Double, "target dot pitch, m", D(calibration.target.pitch), above(0, 0.2)},
      {"calibration", "missing_corner", Type::Bool, "the target's dot at grid (0, 0) is left out", B(calibration.target.missing_corner), flag()},
      {"calibration", "dark_dots", Type::Bool, "dark dots on a bright plate (false: bright on dark)", B(calibration.target.dark_dots), flag()},
      {"calibration", "prior_u", Type::Vec2, "robot-frame direction image +u (columns) roughly points to", V2(calibration.target.prior_u), closed(-1, 1, "a direction: not both 0")},
      {"calibration", "prior_v", Type::Vec2, "robot-frame direction image +v (rows, down) roughly points to", V2(calibration.target.prior_v), closed(-1, 1, "a direction: not both 0")},
      {"calibration", "z_low", Type::Double, "lower target plane, m, robot frame", D(calibration.z_low), envelope_z()},
      {"calibration", "z_high", Type::Double, "upper target plane, m, robot frame", D(calibration.z_high), envelope_z()},
      {"calibration", "mount", Type::Vec3, "the held target's dot grid centre (its top face) from the TCP, hand frame (wrist 0: robot axes), m", V3(calibration.mount), closed(-0.5, 0.5)},
      {"calibration", "file", Type::String, "calibration file to load (holdsite calibrate); \"\": calibrate at start-up, the hand holding the target", "calibration.file", [](ControllerConfig& c, const Value& v) { c.calibration.file = v.str; }, [](const ControllerConfig& c) { return "\"" + c.calibration.file + "\""; }, any_text("a calibration file (holdsite calibrate), or \"\" to calibrate at start-up")},
      {"tools", "prior_pj", Type::Vec2, "with [arm] hand = \"both\": the Beta(successes, failures) prior of the jaws' success rate, before the session's own attempts count", V2(tools.prior_pj), above(0, 1e6)},
      {"tools", "prior_vacuum", Type::Vec2, "the same for the vacuum cup", V2(tools.prior_vacuum), above(0, 1e6)},
      {"tools", "attempt_seconds", Type::Double, "an attempt's expected time without a tool change, s: each tool's rate over this plus its change is its expected parts per second", D(tools.attempt_seconds), above(0, 600)},
      {"tools", "min_rate", Type::Double, "a tool whose rate is below this is not tried when the other tool has no site (the image then gives no attempt)", D(tools.min_rate), closed(0, 1)},
      {"tools", "change_seconds", Type::Double, "the expected time of a tool change (to the tool stand, the changer's own time, back), s", D(tools.change_seconds), closed(0, 600)},
      {"camera", "kind", Type::String,
       "what the bin cameras give: \"intensity\" (8-bit gray) or \"depth\" (16-bit distance, [detector] "
       "depth_mm_per_count mm a count; the PJ filter reads it as height, T in mm; calibrated in the same camera's "
       "infrared image); the cell's cameras must be the same kind (holdsite-sim --camera), or its frames are refused",
       "camera_kind", [](ControllerConfig& c, const Value& v) { c.camera_kind = camera_kind_from_string(v.str); },
       [](const ControllerConfig& c) { return "\"" + std::string(to_string(c.camera_kind)) + "\""; }, one_of("intensity|depth")},
      {"camera", "field", Type::Double,
       "the side of the cell's cameras' square fields, m (the sim's camera.field: holdsite run, campaign and holdsite-sim --field "
       "build the cell with it); 0.36 is the paper's camera, the floor only; 0.495 with [session] image_width = image_height = 176 "
       "sees the whole bin opening (examples/wide_camera.toml); the controller's own view is its calibration's",
       D(camera_field), closed(0.1, 0.6, "the calibration plate (the field + 54 mm) must stay clear of the hand")},
      {"session", "image_width", Type::Int, "camera image width, pixels", I(image_width), closed(robot_spec::kMinImageSide, robot_spec::kMaxImageSide, "the camera's; memory: about 130 MB at 4096x4096")},
      {"session", "image_height", Type::Int, "camera image height, pixels", I(image_height), closed(robot_spec::kMinImageSide, robot_spec::kMaxImageSide, "the camera's; memory: about 130 MB at 4096x4096")},
      {"session", "max_attempts", Type::Int, "holdsites tried per image (the paper: 3)", I(max_attempts), closed(1, 3, "the paper's three")},
      {"session", "retry_distance", Type::Double,
       "after a failed attempt the image's next holdsite is the first of its list at least this far (on the floor) from every "
       "failed attempt of that image (the pile there has moved since the image), if there is one; 0: the list's order, m",
       D(retry_distance), closed(0, 1)},
      {"session", "max_sim_seconds", Type::Double, "give up after this much simulated time, s",
       "max_session_utime",
       [](ControllerConfig& c, const Value& v) { c.max_session_utime = seconds_to_utime(v.num); },
       [](const ControllerConfig& c) { return num(utime_to_seconds(c.max_session_utime)); }, closed(1, 86400, "a simulated day")},
      {"session", "cell_timeout", Type::Double,
       "holdsited: wall-clock seconds without a message from the cell before it is reported lost (commands are held meanwhile), s",
       D(cell_timeout), above(0, 3600)},
  };
  return k;
}

std::string trim(const std::string& s) {
  std::size_t a = 0, b = s.size();
  while (a < b && std::isspace(static_cast<unsigned char>(s[a]))) ++a;
  while (b > a && std::isspace(static_cast<unsigned char>(s[b - 1]))) --b;
  return s.substr(a, b - a);
}

std::string strip_comment(const std::string& line) {
  char quote = 0;  // inside a "basic" or 'literal' string
  for (std::size_t i = 0; i < line.size(); ++i) {
    if ((line[i] == '"' || line[i] == '\'') && (quote == 0 || quote == line[i])) quote = quote ? 0 : line[i];
    if (line[i] == '#' && !quote) return line.substr(0, i);
  }
  return line;
}

bool parse_number(const std::string& t, double& out, bool& is_int) {
  std::string s;
  for (char ch : t)
    if (ch != '_') s += ch;
  if (s.empty()) return false;
  char* end = nullptr;
  out = std::strtod(s.c_str(), &end);
  if (end != s.c_str() + s.size() || !std::isfinite(out)) return false;
  is_int = s.find_first_of(".eE") == std::string::npos;
  return true;
}

Value parse_value(const std::string& raw, const std::string& where) {
  Value v;
  const std::string t = trim(raw);
  if (t == "true" || t == "false") {
    v.type = Type::Bool;
    v.boolean = t == "true";
  } else if (t.size() >= 2 && ((t.front() == '"' && t.back() == '"') || (t.front() == '\'' && t.back() == '\''))) {
    // "basic" or 'literal' (TOML's two one-line strings; no escapes are used by any key)
    v.type = Type::String;
    v.str = t.substr(1, t.size() - 2);
  } else if (!t.empty() && t.front() == '[') {
    if (t.back() != ']') throw ConfigError(where + ": unterminated array (arrays must be on one line)");
    v.type = Type::Vec3;
    std::stringstream ss(t.substr(1, t.size() - 2));
    std::string item;
    while (std::getline(ss, item, ',')) {
      if (trim(item).empty()) continue;
      double d;
      bool is_int;
      if (!parse_number(trim(item), d, is_int)) throw ConfigError(where + ": array item '" + trim(item) + "' is not a number");
      v.vec.push_back(d);
    }
  } else {
    v.type = Type::Double;
    if (!parse_number(t, v.num, v.is_int)) throw ConfigError(where + ": '" + t + "' is not a number, boolean, \"string\" or [array]");
  }
  return v;
}

const char* type_name(Type t) {
  switch (t) {
    case Type::Int: return "an integer";
    case Type::Double: return "a number";
    case Type::Bool: return "true or false";
    case Type::String: return "a \"string\"";
    case Type::Vec2: return "an array of 2 numbers";
    case Type::Vec3: return "an array of 3 numbers";
  }
  return "?";
}

// The range as the docs and errors write it: "1..64" for integers, "(0, 0.1]" for numbers, one
// interval per component for arrays whose components differ, "a|b|c" for choices.
std::string range_text(const Key& k) {
  const Range& r = k.range;
  if (!r.given) return "";
  if (r.choices) {
    std::string out, all = r.choices;
    std::stringstream ss(all);
    std::string item;
    while (std::getline(ss, item, '|')) out += (out.empty() ? "" : ", ") + ("\"" + item + "\"");
    return "one of " + out;
  }
  if (k.type == Type::Bool) return "true or false";
  if (k.type == Type::String) return r.why;
  const int n = k.type == Type::Vec2 ? 2 : k.type == Type::Vec3 ? 3 : 1;
  const auto one = [&](int i) {
    if (k.type == Type::Int) return std::to_string(static_cast<long long>(r.lo[i])) + ".." + std::to_string(static_cast<long long>(r.hi[i]));
    return std::string(r.lo_open ? "(" : "[") + num(r.lo[i]) + ", " + num(r.hi[i]) + (r.hi_open ? ")" : "]");
  };
  bool same = true;
  for (int i = 1; i < n; ++i) same &= r.lo[i] == r.lo[0] && r.hi[i] == r.hi[0];
  std::string out = one(0);
  if (!same)
    for (int i = 1; i < n; ++i) out += " x " + one(i);
  else if (n > 1)
    out = "each in " + out;
  if (*r.why) out += " (" + std::string(r.why) + ")";
  return out;
}

bool in_range(const Range& r, int i, double x) {
  if (!std::isfinite(x)) return false;
  const bool lo_ok = r.lo_open ? x > r.lo[i] : x >= r.lo[i];
  const bool hi_ok = r.hi_open ? x < r.hi[i] : x <= r.hi[i];
  return lo_ok && hi_ok;
}

std::string value_text(const Key& k, const Value& v) {
  switch (k.type) {
    case Type::Int: return std::to_string(static_cast<long long>(v.num));
    case Type::Double: return num(v.num);
    case Type::Bool: return v.boolean ? "true" : "false";
    case Type::String: return "\"" + v.str + "\"";
    case Type::Vec2:
    case Type::Vec3: return vec(v.vec.data(), static_cast<int>(v.vec.size()));
  }
  return "?";
}

// The key's range, checked before its setter runs; the error names the key, the value and the range.
void check_range(const Key& k, const Value& v, const std::string& where) {
  const Range& r = k.range;
  bool ok = true;
  if (r.choices) {
    ok = false;
    std::stringstream ss(r.choices);
    std::string item;
    while (std::getline(ss, item, '|')) ok |= item == v.str;
  } else if (k.type == Type::Int || k.type == Type::Double) {
    ok = in_range(r, 0, v.num);
  } else if (k.type == Type::Vec2 || k.type == Type::Vec3) {
    for (std::size_t i = 0; i < v.vec.size(); ++i) ok &= in_range(r, static_cast<int>(i), v.vec[i]);
  }
  if (!ok)
    throw ConfigError(where + k.table + "." + k.name + " = " + value_text(k, v) + ": out of range; expected " +
                      (k.type == Type::Int ? "an integer " : k.type == Type::Double ? "a number " : "") +
                      (r.choices ? "" : "in ") + range_text(k));
}

// One key's value: its type checked, then its range, then its setter.
void set_key(const Key& k, ControllerConfig& c, const Value& v, const std::string& where) {
  bool ok = false;
  switch (k.type) {
    case Type::Int: ok = v.type == Type::Double && v.is_int; break;
    case Type::Double: ok = v.type == Type::Double; break;
    case Type::Bool: ok = v.type == Type::Bool; break;
    case Type::String: ok = v.type == Type::String; break;
    case Type::Vec2: ok = v.type == Type::Vec3 && v.vec.size() == 2; break;
    case Type::Vec3: ok = v.type == Type::Vec3 && v.vec.size() == 3; break;
  }
  if (!ok) throw ConfigError(where + k.table + "." + k.name + " must be " + type_name(k.type));
  check_range(k, v, where);
  k.set(c, v);
}

}  // namespace

const char* to_string(ConfigType t) {
  switch (t) {
    case ConfigType::Int: return "int";
    case ConfigType::Double: return "float";
    case ConfigType::Bool: return "bool";
    case ConfigType::String: return "str";
    case ConfigType::Vec2: return "vec2";
    case ConfigType::Vec3: return "vec3";
  }
  return "?";
}

std::vector<ConfigKeyInfo> controller_config_keys() {
  const ControllerConfig defaults;
  std::vector<ConfigKeyInfo> out;
  for (const auto& k : keys()) {
    ConfigKeyInfo info{k.table, k.name, k.type, k.get(defaults), k.doc, k.field};
    info.range = range_text(k);
    info.has_range = k.range.given;
    if (k.range.choices) {
      std::stringstream ss(k.range.choices);
      std::string item;
      while (std::getline(ss, item, '|')) info.choices.push_back(item);
    }
    const bool numeric = k.type == Type::Int || k.type == Type::Double || k.type == Type::Vec2 || k.type == Type::Vec3;
    if (numeric && k.range.given) {
      const int n = k.type == Type::Vec2 ? 2 : k.type == Type::Vec3 ? 3 : 1;
      info.min.assign(k.range.lo.begin(), k.range.lo.begin() + n);
      info.max.assign(k.range.hi.begin(), k.range.hi.begin() + n);
      info.min_open = k.range.lo_open, info.max_open = k.range.hi_open;
    }
    out.push_back(std::move(info));
  }
  return out;
}

std::string config_key_value(const ControllerConfig& c, const std::string& table, const std::string& name) {
  for (const auto& k : keys())
    if (table == k.table && name == k.name) return k.get(c);
  throw ConfigError("unknown key '" + name + "' in [" + table + "]");
}

void set_config_key(ControllerConfig& c, const std::string& table, const std::string& name, const ConfigValue& v,
                    const std::string& where) {
  for (const auto& k : keys())
    if (table == k.table && name == k.name) return set_key(k, c, v, where);
  throw ConfigError(where + "unknown key '" + name + "' in [" + table + "] (holdsited --print-config lists every key)");
}

void ControllerConfig::validate() const {
  rescore.validate();
  external.validate();
  detector.validate();
  memory.validate();
  cpu.validate();
  executive.validate();
  calibration.target.validate();
  // Every key's own range (also for a configuration built in code rather than parsed), read back
  // through its getter as the docs show it; then how the keys fit together.
  for (const auto& k : keys()) {
    const Value v = parse_value(k.get(*this), std::string(k.table) + "." + k.name);
    if (k.range.given) check_range(k, v, "");
  }
  const auto pair = [](const char* a, double va, const char* rel, const char* b, double vb) {
    return ConfigError(std::string(a) + " = " + num(va) + " must be " + rel + " " + b + " = " + num(vb));
  };
  if (!(calibration.z_high > calibration.z_low)) throw pair("calibration.z_high", calibration.z_high, "above", "calibration.z_low", calibration.z_low);
  if (!(arm.approach_z > calibration.z_high)) throw pair("arm.approach_z", arm.approach_z, "above", "calibration.z_high", calibration.z_high);
  if (!(arm.transit_z >= arm.approach_z)) throw pair("arm.transit_z", arm.transit_z, "at least", "arm.approach_z", arm.approach_z);
  if (!(arm.open_width <= arm.hand_opening)) throw pair("arm.open_width", arm.open_width, "at most", "arm.hand_opening", arm.hand_opening);
  if (!(arm.carry_min_gap < arm.open_width)) throw pair("arm.carry_min_gap", arm.carry_min_gap, "below", "arm.open_width", arm.open_width);
  if (!(arm.held_min_gap < arm.open_width)) throw pair("arm.held_min_gap", arm.held_min_gap, "below", "arm.open_width", arm.open_width);
  if (max_session_utime <= 0) throw ConfigError("session.max_sim_seconds must be > 0");
  if (camera_kind == CameraKind::Depth) {
    // Refused rather than run on the wrong kind of picture: both read 8-bit gray levels.
    if (rescore.enabled() && !rescore.designed())
      throw ConfigError("rescore.filter = \"" + rescore.filter + "\" with camera.kind = \"depth\": a filter file scores 8-bit "
                        "intensity frames (designed from the intensity image model); on a depth camera set [rescore] filter = "
                        "\"designed\" (designed for depth) or \"none\"");
    if (vision_method != ProposerMethod::Pj)
      throw ConfigError(std::string("detector.method = \"") + to_string(vision_method) + "\" with camera.kind = \"depth\": "
                        "the baselines and the cup's filter read 8-bit intensity frames; on a depth camera use \"pj\" "
                        "(or [vision] source = \"external\", a node of your own)");
  }
  const models::HandModel* h = models::find_hand(arm.both() ? models::kChangerTools[0]->name : arm.hand);
  if (!h) throw ConfigError("arm.hand = \"" + arm.hand + "\": unknown hand; expected one of " + models::hand_names() + ", " + models::kBothHands);
  if (arm.both()) {
    // Both tools: the jaws' filter proposes, the cup's beside it (VisionTask), each on the 8-bit
    // frame, and the controller moves the arm to the tool stand itself.
    if (vision_method != ProposerMethod::Pj)
      throw ConfigError(std::string("detector.method = \"") + to_string(vision_method) + "\" with arm.hand = \"both\": both tools "
                        "run their own filters (the jaws' \"pj\" and the cup's); leave [detector] method out, or set it to \"pj\"");
    if (camera_kind == CameraKind::Depth)
      throw ConfigError("arm.hand = \"both\" with camera.kind = \"depth\": the cup's filter reads 8-bit intensity frames; use "
                        "camera.kind = \"intensity\", or one hand");
    if (external.enabled)
      throw ConfigError("arm.hand = \"both\" with vision.source = \"external\": an external node answers for one tool; use the "
                        "built-in vision, or one hand");
  }
  // Each tool's own filter: the jaws' holdsites are gaps for two fingers, the cup's flat patches
  // for its lip; one aimed with the other's misses by design, so it is refused rather than run.
  const bool cup_hand = h->kind == models::HandKind::Vacuum;
  if (cup_hand && vision_method == ProposerMethod::Pj)
    throw ConfigError("detector.method = \"pj\" with arm.hand = \"" + arm.hand + "\": the jaws' filter finds gaps for two "
                      "fingers, not patches for a suction cup; use detector.method = \"cup\" (or leave it out: it follows the hand)");
  if (!cup_hand && vision_method == ProposerMethod::Cup)
    throw ConfigError("detector.method = \"cup\" with arm.hand = \"" + arm.hand + "\": the cup's filter finds flat patches "
                      "for a suction cup, not gaps for the jaws; use detector.method = \"pj\" (or leave it out: it follows the hand)");
  if (vision_method == ProposerMethod::Cup && rescore.enabled() && !rescore.designed())
    throw ConfigError("rescore.filter = \"" + rescore.filter + "\" with detector.method = \"cup\": a filter file re-ranks jaw "
                      "holdsites; the cup's sites are ranked by its own filter (set [rescore] filter = \"none\" or \"designed\")");
  if (h->kind == models::HandKind::Jaws && !(arm.grip_force <= h->grip_force_max))
    throw pair("arm.grip_force", arm.grip_force, "at most", (std::string("the rated force of [arm] hand \"") + h->name + "\"").c_str(), h->grip_force_max);
}

namespace {
// The known tables, or the known keys of one table, as a list for an error message.
std::string known_tables() {
  std::string out, last;
  for (const auto& k : keys())
    if (k.table != last) out += (out.empty() ? "" : ", ") + std::string(k.table), last = k.table;
  return out;
}
std::string known_keys(const std::string& table) {
  std::string out;
  for (const auto& k : keys())
    if (table == k.table) out += (out.empty() ? "" : ", ") + std::string(k.name);
  return out;
}

// A configuration is a short text file: a binary file (an image, a log given by mistake) is
// refused naming the file and the first byte that cannot be text, not parsed into noise.
void check_text(const std::string& text, const std::string& source) {
  constexpr std::size_t kMaxBytes = 1u << 20;
  if (text.size() > kMaxBytes)
    throw ConfigError(source + ": " + std::to_string(text.size()) + " bytes; a configuration file is at most 1 MiB of TOML text");
  std::size_t i = 0;
  while (i < text.size()) {
    const auto b = static_cast<unsigned char>(text[i]);
    std::size_t n = b < 0x80 ? 1 : (b >> 5) == 6 ? 2 : (b >> 4) == 14 ? 3 : (b >> 3) == 30 ? 4 : 0;
    bool ok = n > 0 && i + n <= text.size() && (b >= 0x20 || b == '\t' || b == '\n' || b == '\r') && b != 0x7f;
    for (std::size_t j = 1; ok && j < n; ++j) ok = (static_cast<unsigned char>(text[i + j]) >> 6) == 2;
    if (!ok) {
      char hex[8];
      std::snprintf(hex, sizeof hex, "0x%02x", b);
      throw ConfigError(source + ": not a text file (byte " + hex + " at offset " + std::to_string(i) +
                        "); expected TOML text in UTF-8");
    }
    i += n;
  }
}
}  // namespace

ControllerConfig parse_controller_config(const std::string& text, const std::string& source) {
  check_text(text, source);
  ControllerConfig c;
  std::map<std::string, const Key*> by_name;
  for (const auto& k : keys()) by_name[std::string(k.table) + "." + k.name] = &k;
  // Two passes: [arm] hand first, since it sets the keys it stands for, and a file that sets one
  // of those too means its own value wherever in the file it stands.
  for (const bool hand_pass : {true, false}) {
    std::stringstream in(text);
    std::string line, table;
    int lineno = 0;
    while (std::getline(in, line)) {
      ++lineno;
      const std::string where = source + ":" + std::to_string(lineno);
      line = trim(strip_comment(line));
      if (line.empty()) continue;
      if (line.front() == '[') {
        if (line.back() != ']') throw ConfigError(where + ": bad table header '" + line + "'");
        table = trim(line.substr(1, line.size() - 2));
        bool known = false;
        for (const auto& k : keys()) known |= table == k.table;
        if (!known) throw ConfigError(where + ": unknown table [" + table + "]; expected one of " + known_tables());
        continue;
      }
      const auto eq = line.find('=');
      if (eq == std::string::npos) throw ConfigError(where + ": expected key = value, got '" + line + "'");
      const std::string name = trim(line.substr(0, eq));
      const std::string full = table + "." + name;
      auto it = by_name.find(full);
      if (it == by_name.end()) {
        if (table.empty()) throw ConfigError(where + ": key '" + name + "' before any [table]; expected a table header, one of " + known_tables());
        throw ConfigError(where + ": unknown key '" + name + "' in [" + table + "]; expected one of " + known_keys(table) +
                          " (holdsited --print-config lists every key)");
      }
      if ((full == "arm.hand") != hand_pass) continue;
      set_key(*it->second, c, parse_value(line.substr(eq + 1), where + ": " + full), where + ": ");
    }
  }
  if (c.rescore.enabled() && !c.rescore.designed() && !c.rescore.filter.empty()) {
    // Loaded here, once, so that a bad file is a configuration error naming it, and the vision
    // task gets the template without touching the file system.
    try {
      c.rescore.file = read_filter_file(c.rescore.filter);
    } catch (const ConfigError& e) {
      throw ConfigError(source + ": [rescore] filter: " + e.what());
    }
    if (c.rescore.pj_sizes) c.detector.window = PJWindow{c.rescore.file.W, c.rescore.file.Lm, c.rescore.file.Lp};
  }
  try {
    c.validate();
  } catch (const ConfigError& e) {
    throw ConfigError(source + ": " + e.what());
  }
  return c;
}

std::string describe_controller_config() {
  const ControllerConfig c;
  std::string out = "# holdsited / holdsite run configuration: every key with its default.\n";
  std::string table;
  for (const auto& k : keys()) {
    if (table != k.table) {
      table = k.table;
      out += "\n[" + table + "]\n";
    }
    const std::string range = range_text(k);
    out += std::string(k.name) + " = " + k.get(c) + "  # " + k.doc + (range.empty() ? "" : "; " + range) + "\n";
  }
  return out;
}

}  // namespace holdsite
