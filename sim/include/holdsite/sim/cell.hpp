// The simulated bin-picking cell: two bins of parts, two receiving sites, a Cartesian robot with a
// parallel-jaw hand, and one overhead camera per bin — an ODE world stepped at a fixed 1 ms.
//
// Frames and units: SI throughout (m, kg, N, s, rad). The world frame is the robot frame: x and
// y horizontal, z up, origin on the cell floor. The robot's pose is that of its tool centre point
// (TCP), the midpoint between the two fingertips; `wrist` is the rotation of the jaws' closing
// direction about +z from +x. Everything the controller may use is in this header; the cameras'
// true projections are private (the controller calibrates from images of the target).
//
// Determinism: the same seed and the same sequence of calls give bit-identical part poses and
// image bytes. ODE's random generator is global, so each cell keeps its own copy of its state and
// swaps it in around every step; calls on different cells are serialised by one process-wide lock.
//
// Errors: configuration and arguments that can never be right (unknown part type, negative
// counts, non-finite numbers, bad image size) throw holdsite::ConfigError naming the input. Robot
// commands that are well-formed but not executable (outside the envelope) are refused through
// the returned CommandReply, never thrown and never executed.
#pragma once

#include <array>
#include <cstdint>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "holdsite/camera_kind.hpp"
#include "holdsite/robot_spec.hpp"
#include "holdsite/models.hpp"

namespace holdsite::sim {

enum class PartType { ConnectingRod, Yoke, Cylinder };
const char* to_string(PartType t);
PartType part_type_from_string(const std::string& name);  // "connecting_rod", "yoke", "cylinder"
const std::vector<std::string>& part_type_names();

enum class Location { BinA, BinB, Hand, Site1, Site2, Out };
const char* to_string(Location l);  // "bin_A", "bin_B", "hand", "site_1", "site_2", "out"

// How a part came to leave the cell, decided by the sim from the part's history since it last
// rested in a bin (what touched it, whether it was in the hand and where it left it). Ground
// truth for statistics; the numbering is cell_truth_t's FALL_* constants.
enum class FallCause {
  KnockedOnDescent,     // touched by the hand during a guarded move down, then over the rim
  KnockedByHand,        // touched by the hand in any other motion (deepen, lift, recovery, carry)
  KnockedByHeldPart,    // hit by a part the hand held (never in the hand itself)
  PulledWithNeighbour,  // hung on a held part without touching the hand, left the hand outside the bins
  DroppedOverBin,       // gripped, left the hand over its bin, and bounced out
  DroppedInCarry,       // gripped, left the hand between the bins and the sites
  OffSite,              // came to, or was let go over, a receiving site and left it
  Other,                // none of these (a pile sliding over the rim, ...)
};
constexpr int kFallCauses = 8;
const char* to_string(FallCause c);  // "knocked_on_descent", ..., "other"

// Bins are 0 ("A") and 1 ("B"); receiving sites 0 ("1") and 1 ("2").
int bin_from_string(const std::string& name);  // "A"/"B" (case-insensitive) → 0/1

// Every speed, acceleration and force limit of the robot, in one place (docs/sim.md lists them).
struct RobotLimits {
  std::array<double, 3> vmax{robot_spec::kVmax[0], robot_spec::kVmax[1], robot_spec::kVmax[2]};  // x, y, z slide speed, m/s
  std::array<double, 3> amax{2.0, 2.0, 2.0};     // m/s²
  std::array<double, 3> fmax{300.0, 300.0, 200.0};  // slide motor force, N
  double wrist_vmax = 3.0;                       // rad/s
  double wrist_amax = 10.0;                      // rad/s²
  double wrist_tmax = 5.0;                       // N·m
  double finger_speed = 0.05;                    // each finger, opening and closing, m/s
  double finger_fmax_open = 40.0;                // N, per finger, while opening
  double grip_force_max = robot_spec::kGripForceMax;          // N, per finger: close() refuses more
  double grip_force_default = robot_spec::kGripForceDefault;  // N, per finger
  double guarded_speed_max = robot_spec::kGuardedSpeedMax;    // m/s along the guarded direction
  double overload_force = 30.0;                  // N, net contact force on the hand that aborts
  double position_gain = 40.0;                   // 1/s, servo gain of every axis on its reference
};

// The envelope: a TCP target outside it is refused. Slightly inside the slides' mechanical stops.
struct Envelope {
  std::array<double, 3> lo{robot_spec::kEnvelopeLo[0], robot_spec::kEnvelopeLo[1], robot_spec::kEnvelopeLo[2]};
  std::array<double, 3> hi{robot_spec::kEnvelopeHi[0], robot_spec::kEnvelopeHi[1], robot_spec::kEnvelopeHi[2]};
  double wrist_lo = -3.1416, wrist_hi = 3.1416;
};

// The hand's geometry (metres): a parallel jaw by default (models::kHandPj), or what
// CellConfig::use_hand makes of another hand model. max_opening is the largest gap between the
// jaws' inner faces (the vacuum cup: its lip's diameter, the widest OPEN it accepts).
struct HandGeometry {
  models::HandKind kind = models::HandKind::Jaws;
  double max_opening = robot_spec::kMaxOpening;  // 1.5 × the connecting rod's 20 mm shaft: never two shafts
  double finger_thickness = models::kFingerThickness; // along the closing direction (fits the PJ minus band, 4 px)
  double finger_width = models::kFingerWidth;     // across it (inside the filter width W, 9 px)
  double finger_length = 0.045;    // below the palm (the cup: palm to the relaxed lip)
  double palm_length = 0.06, palm_width = 0.03;  // along and across the closing direction
  double proximity_range = 0.037;  // palm-to-surface distance at which the proximity sensor trips:
                                   // the fingertips are then 8 mm below the surface it sees
  double grasp_beam_height = 0.004;// grasp-sensor light beam, above the fingertips
  double finger_mu = 0.8;          // rubber-faced finger pads (μ with steel = sqrt(0.8·0.4) ≈ 0.57); the cup's lip too
  // The vacuum cup (kind Vacuum; models::HandModel says what each is).
  double effective_diameter = 0, vacuum_kpa = 0, bellows_stroke = 0, bellows_tilt_deg = 0, lip_compliance = 0, lip_stretch = 0;
};

// Image model (paper Eqs. 11-12) and camera. Gray = 255·gain·L(x,y)·c·cos^k(a)·exp(-3 d / c_w),
// blurred (defocus, Gaussian sigma), plus Gaussian noise, rounded to 8 bits.
struct CameraParams {
  // The paper's camera: the bin floor. field 0.495 with size 176 sees the whole bin opening (0.475 m
  // between the wall tops) and its rims at the same 2.81 mm a pixel (docs/sim.md).
  int size = 128;                 // pixels, square
  double field = 0.36;            // m, side of the square field (orthographic: the same at every height)
  double gain = models::kGain;
  double cos_exponent = models::kCosExponent;      // the paper's cos²
  double c_w = models::kCw;              // m: light falls to e^-3 ≈ 5 % at this depth below the pile top
  double illumination_variation = 0.12;  // relative fall-off towards the corners, plus a gradient
  double blur_sigma = models::kBlurSigma128;        // px at 128 (scaled with size), defocus / anti-alias
  double noise_sigma = 1.5;       // gray levels
  double reflectance_spread = 0.10;  // per-part relative reflectance variation (uniform ±)
  // What the cell's cameras send (CellServer): intensity frames, or a depth sensor's 16-bit
  // distance (bin frames) with its registered infrared image (calibration frames). The depth
  // sensor model (render.cpp, docs/sim.md): an active-stereo camera of the Intel RealSense D415's
  // class, its noise and dropouts as below.
  CameraKind kind = CameraKind::Intensity;
  double depth_mm_per_count = 0.1;     // mm per depth count (the D415's "depth units", settable to 0.1 mm)
  double depth_baseline = 0.055;       // m between the stereo imagers (D415 datasheet: 55 mm); the occlusion shadows
  double depth_focal_px = 1004.6;      // px: D415 at 1280 px wide, HFOV 65°: 640 / tan(32.5°)
  double depth_subpixel = 0.08;        // px RMS disparity error (Intel's tuning guide: typically 0.05-0.1)
  double depth_max_incidence = 1.309;  // rad (75°, assumed): steeper surfaces return no data
};

struct PhysicsParams {
  double dt = 0.001;          // s, fixed step
  int iterations = 20;        // QuickStep
  double mu_steel = 0.4;      // steel on steel (parts, bin)
  double mu_titanium = 0.36;
  double rolling_resistance = 0.0005;  // m (torque = this × normal force) on contacts of cylinders
  double erp = 0.2, cfm = 1e-6;
  double settle_speed = 0.005;      // m/s: "settled" when every part's mean speed ...
  double settle_spin = 0.05;        // rad/s ... and mean turning rate stay below these ...
  double settle_hold = 0.2;         // s ... over a window this long (then the load sleeps)
  double settle_timeout = 6.0;      // s of simulated time at most
  double penetration_limit = 0.003; // m, the largest contact depth the tests accept
};

// A bright mark painted on a bin's floor: to the camera it looks like a part's shaft (a false
// holdsite), to the hand it is flat floor that can never be grasped (tests of the failure memory).
struct FloorMark {
  bool on = false;
  double dx = 0, dy = 0;        // m: centre, from the bin floor's centre (robot frame)
  double length = 0.06;         // m
  double width = 0.02;          // m (a connecting rod's shaft)
  double angle = 0.5;           // rad: direction of the length from +x towards +y
  double reflectance = 0.72;    // a connecting rod's
};

struct CellConfig {
  std::uint64_t seed = 0;
  std::array<FloorMark, 2> marks{};  // per bin
  // The receiving sites are conveyors: a part that has come to rest on a site's plate is carried
  // off (out of the world, still counted on that site), as the next station of a real cell would
  // take it, so later releases do not land on a growing pile and knock it off the 20 cm plate.
  // false: parts stay on the plate where they land.
  bool site_conveyor = true;
  CameraParams camera;
  PhysicsParams physics;
  RobotLimits limits;
  Envelope envelope;
  HandGeometry hand;
  std::string hand_name = "pj";  // models::kHands, or "both"; what the cell publishes in arm_status_t.hand
  // "both": the tool changer (models::kChangerTools; change_tool()); `hand` is the mounted tool's.
  bool tool_changer = false;
  // The hand model `name` (models::find_hand): its geometry, force and finger speed. Call it
  // before any override of hand.* or limits.*; throws ConfigError naming the hand otherwise.
  void use_hand(const std::string& name);
  void validate() const;  // throws ConfigError naming the field
};

struct PartCount {
  PartType type;
  int count;
};

struct LoadReport {
  int bin = 0;
  int dropped = 0;          // parts dropped in this load
  bool settled = false;     // within settle_timeout
  double settle_time = 0;   // simulated seconds until settled
  double wall_seconds = 0;  // wall time of the load
  double max_penetration = 0;
};

enum class CommandState { Idle, Running, Done, Failed };
const char* to_string(CommandState s);

struct CommandReply {
  bool accepted = false;
  std::string reason;  // why refused; empty when accepted
  int id = 0;          // id of the accepted command (status reports it)
};

// One command channel's progress (the vacuum cup: close() turns the suction on, "holding" once the
// lip has sealed, "closed_empty" when it has not within 0.3 s, "slipped" when the seal is lost;
// open() turns it off, "opened"). reason, when finished: arm "reached", "proximity", "stopped";
// gripper "opened", "holding" (the grasp beam is interrupted when the jaws stall), "closed_empty"
// (they closed on nothing), "slipped" (was holding; the beam has been clear for 20 ms and the
// jaws have closed 2 mm further since),
// "stopped". Failures: arm "overload", "depth_limit" (guarded travel used up without proximity),
// "blocked" (target not reached 1.5 s after the profile ended); gripper "blocked".
struct ChannelStatus {
  int id = 0;
  CommandState state = CommandState::Idle;
  std::string reason;
};

struct RobotStatus {
  double time = 0;                 // simulated seconds since the cell was made
  double x = 0, y = 0, z = 0;      // TCP, from the slides' encoders
  double wrist = 0;                // rad
  double gap = 0;                  // jaws' inner gap, m
  bool moving = false;             // any axis or finger moving under a command
  bool proximity = false;          // something within proximity_range below the palm
  bool grasp = false;              // the grasp beam between the fingers is interrupted
  bool vacuum = false;             // the vacuum cup's switch: its lip is sealed on a part under suction
  bool overload = false;           // net contact force on the hand above overload_force now
  double hand_force = 0;           // N, that net contact force (low-passed, 5 ms)
  std::string overload_detail;     // the last overload abort: force and what the hand hit
  bool palm_contact = false;       // contact sensing: the palm touched something in the last step
  std::array<bool, 2> finger_contact{};  // finger 1 (on the jaws' +x side), finger 2
  ChannelStatus arm, gripper;
};

struct PartState {
  int id = 0;
  PartType type = PartType::ConnectingRod;
  Location location = Location::Out;
  int loaded_bin = 0;              // the bin it was dropped into
  std::array<double, 3> position{};  // centre of mass, world
  std::array<double, 4> quaternion{};  // w, x, y, z
  bool awake = false;              // enabled in ODE (not auto-disabled or frozen)
  double mass = 0;                 // kg
  int fall_cause = -1;             // a FallCause once it has left the cell (location out), else -1
  // Ground truth for tests and analysis, never for the controller: the centre and unit axis of
  // the part's main graspable feature (a rod's shaft, a yoke's web, a cylinder's axis), world.
  std::array<double, 3> feature_centre{}, feature_axis{};
};

// A rendered frame. gray: size×size row-major; depth: distance from the camera plane along the
// optical axis, m (for rays that hit nothing: +inf).
struct Frame {
  int size = 0;
  std::vector<std::uint8_t> gray;
  std::vector<float> depth;
  // The depth sensor's output (CameraParams::kind = Depth, or render(..., sensor = true)): distance
  // in counts of depth_mm_per_count mm, with its noise; 0 = no data (dropout). Else empty.
  std::vector<std::uint16_t> depth_counts;
  std::uint64_t index = 0;         // frames rendered of this bin so far (noise is seeded by it)
};

class Cell {
 public:
  explicit Cell(const CellConfig& config = {});
  ~Cell();
  Cell(const Cell&) = delete;
  Cell& operator=(const Cell&) = delete;

  const CellConfig& config() const;

  // --- world -----------------------------------------------------------------------------
  // Drops the parts from random poses above `bin` (seeded) and steps until settled. Each call
  // draws the next pile of the seed's sequence; `pile` >= 1 draws that pile of the sequence
  // instead (the first load's bins A and B are piles 1 and 2), so a soak can repeat one load.
  LoadReport load(int bin, const std::vector<PartCount>& parts, int pile = 0);
  // Puts every part of `bin` to sleep until something awake touches it (speed, not physics).
  void freeze(int bin);
  void step();                    // one physics step (dt)
  void advance(double seconds);   // whole steps covering `seconds` (>= 0)
  // Steps until both command channels are idle/finished or `timeout` passes. True if finished.
  bool wait(double timeout);
  double time() const;

  // --- robot (robot frame = world frame) --------------------------------------------------
  // An overload (the net force on the hand past limits.overload_force, and grown since the command
  // began) stops a motion with "overload" unless `abort_on_overload` is false: then the motors
  // push on at their force limits, and the overload is only reported.
  CommandReply move_to(double x, double y, double z, double wrist, bool abort_on_overload = true);
  // Straight-line move of the TCP along unit `direction` for at most `max_travel` m at `speed`,
  // ending early when the proximity sensor trips (done, "proximity") or the overload sensor
  // fires (failed, "overload"); travel exhausted without either → failed, "depth_limit".
  CommandReply guarded_move(const std::array<double, 3>& direction, double max_travel, double speed, bool abort_on_overload = true);
  CommandReply guarded_move_down(double max_travel, double speed);
  CommandReply open(double gap);
  CommandReply close(double force);
  CommandReply stop();
  // The tool changer (a cell built with hand "both"): at the tool stand (the TCP within 2 mm of
  // models::kToolStation, wrist 0, the arm idle, nothing held), puts the mounted tool into its nest
  // and takes `tool` ("pj" or "vacuum"), on the gripper channel: done ("changed") after
  // models::kToolChangeSeconds, from when on that tool's physics acts (its geometry, sensors and
  // gripper); the tool already mounted: done at once ("mounted"). Refused otherwise, saying why.
  CommandReply change_tool(const std::string& tool);
  // The tool mounted now ("pj" or "vacuum" with the changer; else the hand), and changes done.
  const std::string& mounted_tool() const;
  int tool_changes() const;
  RobotStatus status() const;

  // --- parts ------------------------------------------------------------------------------
  std::vector<PartState> parts() const;
  std::vector<int> parts_in_hand() const;  // more than one: a double pick
  // Parts with a body in the physics world: a part that has left for good (carried off by a
  // conveyor, or at rest out of the cell) is taken out of it and only its record stays in parts().
  int parts_in_world() const;
  // The work a step's cost follows, so that a soak can tell more work from a slower step.
  // Diagnostics only: nothing reads them back into the simulation, and the checkpoint holds only
  // `steps` (the clock's), so after a restore the other two count from the restore.
  struct Work {
    std::int64_t steps = 0;             // physics steps
    std::int64_t contact_joints = 0;    // contact joints the steps made (the solver's rows, three each)
    std::int64_t awake_part_steps = 0;  // parts awake and touching something, summed over the steps
  };
  Work work() const;
  // Count of parts per location, indexed by Location.
  std::array<int, 6> census() const;
  // Parts that have left the cell, per FallCause (sums to census()[Out]).
  std::array<int, kFallCauses> fallen_by_cause() const;
  // Both, and the parts in the hand (parts_in_hand()), in one pass over the parts in the world:
  // the parts out of it are counted as they leave, so this costs the same after many loads as
  // after one (the cell server publishes it at every GRANT).
  struct Tally {
    std::array<int, 6> census{};
    std::array<int, kFallCauses> fallen_by_cause{};
    std::vector<int> in_hand;
  };
  Tally tally() const;
  // Deepest contact between any two parts or a part and the bin/cell now, m (all pairs, also
  // sleeping ones), and the two geoms' owners ("part 3", "bin A", ...).
  std::pair<double, std::string> max_penetration() const;

  // --- camera -----------------------------------------------------------------------------
  Frame render(int bin, int size = 0);         // size 0: the configured size
  // The same, with the depth sensor's output in depth_counts (always so for a depth camera).
  Frame render(int bin, int size, bool sensor);
  // Parts crossed by each pixel's ray (0 = bare floor), for pile statistics.
  std::vector<std::uint8_t> layers(int bin, int size = 0) const;

  // Calibration target: a 0.4 m white plate with a 7×7 grid of black dots (8 mm radius) at 40 mm pitch, placed level
  // over `bin` with its top `height` m above the bin floor, visible only to the camera (it is a
  // fixture held by a stand outside the parts' way, so it never disturbs the pile). The dots'
  // centres in robot coordinates come from calibration_points(bin) (row-major, 7 rows of 7, empty
  // when no target is placed there); remove it with a negative height.
  void place_calibration_target(int bin, double height);
  std::vector<std::array<double, 3>> calibration_points(int bin) const;
  // The same target held by the hand, as a real cell calibrates: while held for `bin`, that
  // bin's camera sees the plate where the hand actually is, its top face (the dots' plane) and
  // dot grid centre at the TCP + calibration_target_mount() turned with the hand (at wrist 0 in
  // robot axes: the plate hangs on a bracket beside the hand, so the hand stays out of the view).
  // Render-only, like the fixture: it touches nothing. The controller knows the mount (its
  // [calibration] mount) and the hand's reported position, never the plate's.
  void hold_calibration_target(int bin, bool hold);
  static std::array<double, 3> calibration_target_mount();
  // What the cell publishes about each camera (camera_info_t): a fingerprint of its pose, field
  // and image size; a calibration made for another camera does not fit this one.
  std::string camera_fingerprint(int bin) const;
  // The hand the cell was built with (CellConfig::hand_name), published with every arm status so
  // that a controller configured for another hand refuses to drive it. With the tool changer
  // "both/pj" or "both/vacuum": both tools, and the one mounted (the changer's tool sensor).
  const std::string& hand_name() const;

  // Geometry for documentation and tests: the bin's floor centre (x, y, z of the floor top),
  // floor side, wall height, and receiving site centres.
  std::array<double, 3> bin_floor_centre(int bin) const;
  double bin_floor_size() const;
  double bin_wall_height() const;
  std::array<double, 3> site_centre(int site) const;
  double shaft_width() const;  // connecting rod shaft, m

  // --- checkpoint (holdsite-sim --checkpoint; sim/snapshot.cpp) ------------------------------
  // The whole state between two steps, as bytes: every body's pose and velocity to the bit, the
  // servo profiles, command channels, sensors, rest windows and conveyors, the clock and ODE's
  // random state. restore_state() puts it into a cell made with the same config that has loaded
  // nothing, which then reports what this one reports (status, parts, census, frames) and steps
  // as this one would, to the bit: the cell keeps no state of ODE's that matters and that it
  // cannot read (its auto-disable is the cell's own; contacts are made in a fixed order).
  // Returns the bodies whose orientation could only be set to within an ulp (ODE normalises what
  // it is given; 0 in every case seen). Throws ConfigError naming `source` (another seed,
  // damaged or cut-short bytes).
  std::string save_state() const;
  int restore_state(const std::string& bytes, const std::string& source);

  struct Impl;

 private:
  std::unique_ptr<Impl> impl_;
};

}  // namespace holdsite::sim
