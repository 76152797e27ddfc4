// Internals shared by the sim's translation units (world, robot, renderer). Not installed.
#pragma once

#include <ode/ode.h>

#include <array>
#include <cstdint>
#include <mutex>
#include <string>
#include <vector>

#include "holdsite/sim/cell.hpp"

namespace holdsite::sim {

// Who a geom belongs to. Parts use their id (>= 0).
// kParked: the geoms of the tool changer's tool in its nest (disabled: nothing collides with them,
// no ray or camera sees them).
enum Owner : int { kBinA = -1, kBinB = -2, kSite1 = -3, kSite2 = -4, kCellFloor = -5, kRobot = -10, kTarget = -20, kParked = -30 };
std::string owner_name(int owner);

enum class Shape { Box, Capsule, Cylinder, Sphere };

// A primitive as the ray caster sees it: world pose and dimensions. `a, b, c` are the half sizes
// of a box; for capsules and cylinders a = radius, b = half length of the axis (local z); for
// spheres a = radius.
struct Prim {
  Shape shape = Shape::Box;
  double R[9]{};  // row-major, local → world
  double p[3]{};
  double a = 0, b = 0, c = 0;
  int owner = kCellFloor;
  double reflectance = 0.5;
  bool dots = false;  // the calibration target's dot texture (local x, y)
};

struct GeomRec {
  dGeomID id = nullptr;
  Shape shape = Shape::Box;
  double a = 0, b = 0, c = 0;
  int owner = kCellFloor;
  int hand_part = -1;  // robot geoms: 0 palm, 1 finger 1 (+x of the jaws), 2 finger 2
  double reflectance = 0.5;
  double mu = 0.4;
};

struct PartRec {
  PartType type = PartType::ConnectingRod;
  dBodyID body = nullptr;
  dSpaceID space = nullptr;  // the part's own geoms: the sweep sees one box per part, never pairs within it
  int first_geom = 0, n_geoms = 0;
  int loaded_bin = 0;
  double reflectance = 0.7;
  bool geoms_on = true;   // false while asleep and nothing awake is near: out of collision
  int carried_off = -1;   // site (0, 1) whose conveyor took it away, -1: still in the world
  // Out of the ODE world (Impl::retire): body == nullptr, no geoms, and what parts() reports of it
  // (position, orientation, mass, feature) kept here as it was when it left.
  PartState gone;
  // Rest detection over 0.1 s windows (see Impl::rest_check).
  std::array<double, 7> win_pose{};
  bool win_valid = false, win_robot = false;
  double aabb[6]{};       // union of its geoms' boxes, kept while asleep
  // History since it last rested in a bin, for the cause of a fall (Impl::track_history).
  bool hist_descent = false;   // the hand touched it during a guarded move
  bool hist_hand = false;      // the hand touched it in another motion
  bool hist_held_part = false; // a part in the hand touched it
  bool hist_in_hand = false, hist_gripped = false, hist_on_site = false;
  std::array<double, 3> left_hand_at{};  // its last position while in the hand
  int fall_cause = -1;         // FallCause, decided when it is first found out of the cell
  // ODE's auto-disable, kept here instead of inside ODE (Impl::auto_disable): the same rule, but
  // state a checkpoint can save. The velocity samples, the next one's slot, whether all slots
  // are filled, and the idle steps still needed.
  std::array<std::array<double, 6>, 10> adis_samples{};
  int adis_next = 0;
  bool adis_ready = false;
  int adis_steps_left = 0;
};

// One-dimensional online trajectory: moves s towards `target` with |v| <= vmax, |a| <= amax.
struct Profile {
  double s = 0, v = 0, target = 0, vmax = 1, amax = 1;
  void step(double dt);
  bool at_target() const { return s == target && v == 0.0; }
  void stop_soon() { target = s + (v > 0 ? 1 : -1) * v * v / (2 * amax); }
};

// Camera of one bin: orthographic, ray direction k, image axes eu (columns) and ev (rows).
struct Camera {
  double origin[3]{};  // centre of the image on the camera plane
  double k[3]{}, eu[3]{}, ev[3]{};
  double fov = 0.36;   // m, side of the square field (the bin floor)
  double illum_dx = 0, illum_dy = 0;  // direction of the illumination gradient
};

// Nearest intersection with t in (0, tmax) of the ray o + t d; n is the outward world normal.
bool intersect(const Prim& pr, const double o[3], const double d[3], double tmax, double& t, double n[3]);
Prim prim_of(const GeomRec& g);

struct Cell::Impl {
  CellConfig cfg;
  dWorldID world = nullptr;
  dSpaceID dyn = nullptr, stat = nullptr;
  dJointGroupID contacts = nullptr;
  unsigned long ode_rng = 0;
  std::uint64_t loads = 0;
  double time = 0;
  std::int64_t steps = 0;
  std::int64_t work_contacts = 0, work_awake = 0;  // Cell::work(); not in the checkpoint

  std::vector<GeomRec> geoms;  // the static cell, the robot, then the parts in the world, by id
  std::vector<PartRec> parts;  // every part ever loaded, by id (its census record)
  // Ids of the parts still in the world, ascending: the per-step loops visit these only, so a
  // step costs the same after many loads (a soak) as after one (Impl::retire).
  std::vector<int> live;

  // Geometry of the cell (metres).
  static constexpr double kFloor = 0.36, kFloorZ = 0.02, kWallH = 0.10, kWallSlope = 0.5235987755982988;  // 30°
  static constexpr double kSiteSize = 0.20, kSiteZ = 0.04;
  static constexpr double kOnCellFloor = 0.005;  // m: a part whose lowest point is below this lies on the cell floor (z = 0)
  std::array<std::array<double, 2>, 2> bin_xy{{{0.35, 0.35}, {0.85, 0.35}}};
  std::array<std::array<double, 2>, 2> site_xy{{{0.35, 0.78}, {0.85, 0.78}}};
  Camera cams[2];
  std::uint64_t frames[2]{0, 0};
  double target_height[2]{-1, -1};
  bool target_held[2]{false, false};  // the hand holds the calibration target over this bin
  // Where the held target's dot grid centre (its top face) is from the TCP, hand frame (wrist 0:
  // robot axes): the plate hangs on a bracket beside the hand, so the hand stays out of the view.
  static constexpr double kTargetMount[3] = {0.0, -0.30, -0.08};
  // The calibration plate's side: 27 mm beyond the field on each side (the camera's tilt moves
  // the field 8 mm between the plate's two heights), at least 0.40 m.
  static double plate_side(double field) { return std::max(0.40, field + 0.054); }

  // Robot.
  dBodyID xcar = nullptr, ycar = nullptr, zram = nullptr, wrist = nullptr, f1 = nullptr, f2 = nullptr;
  dJointID jx = nullptr, jy = nullptr, jz = nullptr, jw = nullptr, jf1 = nullptr, jf2 = nullptr;
  std::array<double, 3> home{0.60, 0.66, 0.40};
  double palm_h = 0.02;
  std::array<double, 3> ref{};  // TCP reference the servos follow
  double ref_w = 0;
  std::array<double, 3> path_p0{}, path_u{};
  Profile path, wprof;
  enum class ArmMode { Hold, Move, Guarded } arm_mode = ArmMode::Hold;
  std::array<double, 4> move_target{};
  double arm_settle_timer = 0;
  double arm_start_force = 0;  // hand force when the running arm command began
  bool guarded_tripped = false;
  bool arm_abort_on_overload = true;  // the running arm command's: an overload stops it (arm_command_t)
  ChannelStatus arm, grip;
  int next_id = 1;
  enum class GripMode { Open, Close } grip_mode = GripMode::Open;
  double grip_target_pos = 0, grip_force = 0, grip_timer = 0, grip_still = 0, grip_gap_mark = 0, grip_clear = 0, grip_hold_gap = 0;
  bool stop_requested = false;

  // The vacuum cup (cfg.hand.kind Vacuum): the lip is a body on a sprung slider under the palm
  // (the bellows); no fingers (f1, f2, jf1, jf2 null).
  dBodyID cup = nullptr;
  dJointID jcup = nullptr;
  bool vacuum_hand() const { return cfg.hand.kind == models::HandKind::Vacuum; }
  // The robot's bodies in a fixed order (a checkpoint's): the carriages, the ram, the wrist, then
  // the fingers or the cup.
  std::vector<dBodyID> robot_bodies() const {
    if (vacuum_hand()) return {xcar, ycar, zram, wrist, cup};
    return {xcar, ycar, zram, wrist, f1, f2};
  }
  // The tool changer (cfg.tool_changer): both tools are built, the one in its nest parked (its
  // joints gone, its bodies and geoms disabled); cfg.hand and the finger limits are the mounted
  // tool's, so everything above that reads them follows the tool mounted.
  HandGeometry tools[2];                   // the jaws' (models::kChangerTools[0]) and the cup's
  std::array<double, 3> tool_limits[2]{};  // finger_speed, grip_force_max, grip_force_default
  int mounted = 0;                         // models::kChangerTools index (jaws 0, cup 1)
  int tool_target = -1;                    // a change under way to this tool (gripper channel)
  double tool_timer = 0;
  int tool_changes = 0;
  std::string hand_label;                  // what hand_name() reports: the hand, or "both/<mounted tool>"
  std::vector<int> tool_geoms[2];          // indices in geoms of each tool's geoms
  void park_tool(int t);
  void mount_tool(int t);
  bool suction = false, sealed = false;
  int sealed_part = -1;
  static constexpr int kCupRays = 25;  // the lip's ring (16), a ring at half its radius (8), its centre
  std::array<double, kCupRays> seal_gap{};  // each ray's gap below the lip when the seal was made
  std::array<double, 3> seal_point{};       // where the suction acts on the part (the centre ray's hit)
  std::array<double, 3> suction_on_cup{};   // the force of the last step on the cup, N
  // Casts the lip's rays down at the surface under it: each ray's gap below the lip plane (m) and
  // the part it meets (-1: none, or something that is no part). False when any ray meets nothing
  // within reach.
  bool cup_rays(std::array<double, kCupRays>& gap, std::array<int, kCupRays>& owner, std::array<double, 3>& centre_hit) const;
  // The seal: every ray on one part, the surface within the lip's compliance of a plane that
  // faces the cup within the bellows' tilt, and the lip touching it.
  bool seal_test(int& part, std::array<double, kCupRays>& gap, std::array<double, 3>& centre_hit, std::string* why = nullptr) const;
  void apply_suction();
  // Nearest hit of a ray on parts or the static cell and its owner (kCellFloor for nothing: +inf).
  double ray_cast_owner(const double o[3], const double d[3], double tmax, int& owner) const;

  // Sensors, refreshed after every step.
  bool proximity = false, grasp = false, overload = false;
  std::array<bool, 3> hand_touch{};       // palm, finger 1, finger 2 touched something this step
  std::array<bool, 3> hand_touch_step{};  // being collected during the step
  double hand_force = 0;      // net contact force on the hand, low-passed (tau = 5 ms) like a breakaway's spring

  // Contacts of the last step.
  static constexpr int kMaxFeedback = 4096;
  std::vector<dJointFeedback> feedback;
  std::vector<std::array<int, 2>> feedback_side;  // per feedback: which of body1/body2 is robot
  std::vector<int> feedback_other;                // per feedback: owner of the geom the hand touches
  int hand_contact = 0;                           // owner pushing hardest on the hand last step
  std::string overload_detail;
  int n_feedback = 0;
  std::vector<std::array<int, 2>> touching;  // owner pairs in contact
  double step_max_depth = 0;

  explicit Impl(const CellConfig& c);
  ~Impl();

  // world (cell.cpp)
  void build_static();
  int add_static_box(double lx, double ly, double lz, const double pos[3], const dMatrix3 R, int owner, double refl);
  int make_part(PartType type, int bin, double refl);
  void physics_step();
  void set_geoms(const PartRec& p, bool on);
  void update_collision_set();
  void rest_check();
  void auto_disable();
  static constexpr int kAdisSteps = 40;          // idle steps before a part sleeps
  static constexpr double kAdisLinear = 0.004;   // m/s, mean over the samples
  static constexpr double kAdisAngular = 0.04;   // rad/s
  bool carry_off(PartRec& p);
  void retire(PartRec& p);
  PartState state_of(int part, const std::vector<char>& in_hand) const;
  void track_history();
  FallCause fall_cause_of(const PartRec& p) const;
  bool any_in_hand = false;  // some part was in the hand on the last step
  // track_history's scratch, grown with the parts and set only where needed, so a step costs the
  // parts in the world and not every part ever loaded: touched the hand this step (the ids set are
  // in direct_ids, cleared at the next step); all zeros.
  std::vector<char> direct, no_hand;
  std::vector<int> direct_ids;
  // The census of the parts out of the world, counted as they leave (where they are and why they
  // fell no longer change): a census then costs the parts in the world.
  std::array<int, 6> gone_census{};
  std::array<int, kFallCauses> gone_causes{};
  void count_gone(const PartRec& p);
  // hand_set's union-find and flags, kept between calls and set for the parts in the world only.
  mutable std::vector<int> hs_up;
  mutable std::vector<char> hs_flags;
  void collide_static();
  std::vector<std::pair<std::array<double, 6>, dGeomID>> static_boxes;
  std::vector<std::array<double, 6>> awake_boxes;
  static void near_cb(void* data, dGeomID a, dGeomID b);
  // One touching pair's contacts, geom indices a < b, collected during collision (near_cb).
  struct PendingPair {
    static constexpr int kMax = 6;
    int a = 0, b = 0, n = 0;
    dContactGeom cg[kMax];
  };
  std::vector<PendingPair> pending;
  void make_contacts();
  static void penetration_cb(void* data, dGeomID a, dGeomID b);
  double pen_depth = 0;
  std::string pen_who;
  Location locate(int part, const std::vector<char>& in_hand) const;
  std::vector<char> hand_set() const;

  // robot (robot.cpp)
  void build_robot();
  std::array<double, 4> encoders() const;
  double gap() const;
  void control();        // before a step: references → motor commands
  void sense();          // after a step: sensors and command state
  void sense_arm();      // the arm channel
  void sense_jaws();     // the grasp beam and the gripper channel of the jaws
  void sense_cup();      // the seal, the vacuum switch and the gripper channel of the cup
  void build_cup(const HandGeometry& h);
  void build_fingers(const HandGeometry& h);
  void attach_tool(int t);  // the slider joints of tool t (kChangerTools; or the hand) to the wrist, at rest
  bool vacuum = false;   // the vacuum switch
  bool in_envelope(const std::array<double, 3>& p, std::string& why) const;
  // Nearest hit of a sensor beam on parts or the static cell (never the robot itself), or +inf.
  double ray_cast(const double o[3], const double d[3], double tmax) const;
  void begin_path(const std::array<double, 3>& to, double vmax, double amax_scale);

  // camera (render.cpp)
  void setup_cameras();
  void gather(int bin, std::vector<Prim>& out) const;
  void raster(int bin, int n, std::vector<float>& t, std::vector<float>& cosa, std::vector<float>& refl,
              std::vector<int>& owner, std::vector<std::uint8_t>* layers) const;
};

std::recursive_mutex& ode_lock();
void ensure_ode();  // dInitODE2 once per process, ODE thread data once per thread

}  // namespace holdsite::sim
