// The dual-bin cycle (the paper's Fig. 13) as the arm task. The controller (controller.hpp) runs
// it and the vision task under the executive and talks to the cell only through messages.
//
// Key poses (robot frame, m): HOME between the bins, clear of both cameras' views; above each
// holdsite at approach_z on its line of sight; the receiving site of each bin (clear of both
// views). The arm picks from bin X with X's holdsites while the vision analyses bin Y's newest
// image, then they swap:
//
//   start: HOME; calibrate both cameras: the hand holds the dot target at two heights over each
//     bin, a picture at each (or a calibration file's models); image A and B, analyse A
//   pick X: for attempt k = 1..3 (holdsite k of X's image, each only if the last failed):
//     MOVE over the holdsite at approach_z, wrist at the holdsite's angle → OPEN → GUARDED_MOVE
//     down the pixel's line of sight until the proximity sensor trips → MOVE grasp_depth further
//     down it (stopped by an overload: close there) → CLOSE → MOVE up to
//     approach_z → grasp sensor: held → MOVE up to transit_z and over X's receiving site, MOVE
//     down to its release pose, image X (the arm is clear of X's view), OPEN (release) → next
//     bin; not held → remember the failure, next attempt; lost on the way → OPEN (whatever is
//     stuck on a finger falls there), the attempt has failed
//     a lift that jams: OPEN, lift again; jammed again: back down to where the fingers entered
//     and up once more (unhook), then the attempt has failed
//   three failures (or no holdsite left): MOVE HOME, image X → next bin
//   next bin: the other one if it is not empty, else X again (the cell goes on alone); the
//     arm waits for that bin's analysis: with both bins going that wait is an overrun.
//   a bin is empty when its analysis finds no uninhibited peak above T; both empty: finished.
#pragma once

#include <array>
#include <climits>
#include <cstdint>
#include <string>
#include <vector>

#include "holdsite/control/camera_model.hpp"
#include "holdsite/control/controller_config.hpp"
#include "holdsite/control/executive.hpp"
#include "holdsite/control/tool_chooser.hpp"
#include "holdsite/control/vision_task.hpp"
#include "holdsite/vision/holdsite.hpp"

namespace holdsite {

struct CycleStats {
  int images = 0;            // bin images analysed
  int image_cycles = 0;      // images that gave at least one attempt
  int attempts = 0;
  int removed_at[3] = {0, 0, 0};
  int not_removed = 0;
  int parts_removed = 0;     // successful attempts
  int double_picks = 0;      // successes holding two or more parts (ground truth)
  int overruns = 0;
  int calibrations = 0;
  int timeouts = 0;          // robot commands that did not finish in time (the arm was stopped)
  int outside_bin = 0;       // holdsites skipped because they lay outside the bin (see Cycle::next_site)
  int unreachable = 0;       // holdsites skipped because the hand cannot reach them (Cycle::reachable)
  // Both tools: attempts and successes per tool (kChangerTools), tool changes and their time.
  int tool_attempts[2] = {0, 0};
  int tool_successes[2] = {0, 0};
  int tool_changes = 0;
  std::int64_t tool_change_utime = 0;
  std::int64_t arm_utime = 0;      // µs the arm spent executing commands
  std::int64_t start_utime = -1;   // µs when the session proper began (first bin image)
  std::int64_t end_utime = 0;      // µs when it finished
  bool bin_empty[2] = {false, false};
  bool finished = false;
  std::string failure;       // why the session stopped early ("" if it did not)
};

// The tool an attempt used, for its grasp_result: the hand, or with both tools the one the
// chooser took (tool_chooser.hpp) and what it weighed.
struct AttemptTool {
  std::string tool;               // "pj", "pj-wide", "vacuum"
  bool chosen = false;            // both tools: rate and value are the chooser's, for kChangerTools' tools
  std::array<double, 2> rate{}, value{};
  double change_seconds = 0;      // s of simulated time the tool change before this attempt took (0: none)
};

// The outgoing side the arm task uses: messages only (the controller publishes them).
class RobotPort {
 public:
  virtual ~RobotPort() = default;
  virtual int send_command(int kind, const std::array<double, 3>& position, double wrist,
                           const std::array<double, 3>& direction, double max_distance, double speed, double width,
                           double force, bool abort_on_overload) = 0;
  virtual int request_image(int bin, int kind, double calibration_z) = 0;
  virtual void grasp_result(int bin, int image_index, int attempt, int outcome, const Holdsite& h,
                            const std::array<double, 3>& stop_position, int num_parts, int part_id,
                            std::int64_t attempt_utime, const AttemptTool& tool) = 0;
  // A holdsite passed over without an attempt (holdsite_skip_t's reason).
  virtual void skipped(int bin, int image_index, int reason, const Holdsite& h) = 0;
};

// The latest robot state, as the controller decoded it from HOLDSITE_ARM_STATUS.
struct RobotState {
  std::int64_t utime = 0;
  int command_id = 0;
  bool done = false;
  int stop_reason = 0;
  std::int64_t done_utime = 0;
  std::array<double, 3> position{};
  double wrist = 0, gap = 0;
  bool proximity = false, grasp = false, overload = false, moving = false;
  bool vacuum = false;  // the vacuum cup's switch (the cup's grasp sensor)
  std::string reason;   // why the robot refused command_id (stop_reason STOP_REJECTED)
  int num_held = 0;
  int first_held = -1;
};

// Where the cycle is, as far as a checkpoint needs it: the bin the arm works on, the newest image
// of each bin whose holdsites it took, and the loads done (holdsited --loads).
struct CyclePosition {
  int bin = 0;
  int consumed_index[2] = {-1, -1};
  int outside_only[2] = {0, 0};
  int loads_done = 0;
  // The OPEN that releases a carried part at its site was sent (the success is counted when it is
  // done): a controller resumed from here counts it, unless the part is still in the hand.
  bool releasing = false;
  int attempt = 1;
  // While releasing: what the grasp_result of that delivery says (Cycle::release), so that a
  // controller resumed after the part has left the hand publishes it as the dead one would have.
  int image_index = -1;
  double site_cx = 0, site_cy = 0, site_angle_deg = 0;
  std::array<double, 3> stop_position{};
  int held_at_lift = 0, first_held = -1;
  std::int64_t attempt_start = 0;
  // The RELOAD (holdsited --loads) with this command id was sent: a controller resumed from here
  // knows from the cell's command id whether the cell has reloaded already.
  bool reloading = false;
  int reload_command = 0;
};

class Cycle final : public ArmTask {
 public:
  Cycle(const ControllerConfig& config, VisionTask& vision, RobotPort& port, Trace& trace);

  bool ready(std::int64_t now, std::int64_t* since) const override;
  void run(std::int64_t now) override;
  Wait waiting() const override { return wait_; }
  std::int64_t deadline() const override { return wait_ == Wait::Robot && state_ != State::Start ? deadline_ : INT64_MAX; }

  // Inputs from the controller.
  void on_status(const RobotState& s) { robot_ = s; }
  void on_calibration_image(int bin, double z, const std::uint8_t* data, int width, int height, std::int64_t utime);
  void on_bin_image(int bin, std::int64_t utime) { last_image_utime_[bin] = utime, awaiting_image_[bin] = false; }

  const CycleStats& stats() const { return stats_; }
  // Both tools: the tool mounted now (kChangerTools index) and the chooser's last choice.
  int tool() const { return mounted_; }
  const ToolChoice& last_choice() const { return choice_; }
  const CameraModel& camera(int bin) const { return camera_[bin]; }
  // Replaces a bin's camera model (tests: a deliberately wrong model must make grasps fail).
  // Installs a camera model (a calibration file's, or a test's) and, with [rescore] filter =
  // "designed", the filters designed at its scale. Returns "" or why the filters could not be made.
  std::string set_camera(int bin, const CameraModel& m);
  // A bin's model from a calibration file, before the session starts: with both loaded the
  // start-up skips the held-target calibration (the designed filters are installed after it).
  void use_calibration(int bin, const CameraModel& m) { camera_[bin] = m, preloaded_[bin] = true; }
  bool calibrated(int bin) const { return camera_[bin].valid(); }
  int current_bin() const { return bin_; }
  // Robot-frame geometry of a holdsite under a bin's camera model.
  // Each for the mounted tool (config_.arm), or for the tool `arm` describes (with both tools,
  // the one not mounted: its sites are judged by its own reach model).
  double wrist_for(int bin, const Holdsite& h) const { return wrist_for(bin, h, config_.arm); }
  double wrist_for(int bin, const Holdsite& h, const ArmMotion& arm) const;
  // Footprint of a bin's camera view on the floor and the upper plane, m: {xmin, ymin, xmax, ymax}.
  std::array<double, 4> view_box(int bin) const;
  bool clear_of_view(int bin, const std::array<double, 3>& p) const;
  // The reach model, from the controller's own knowledge (config: the bins' floor and walls, the
  // hand, the envelope; the camera model): the bin's surface under (x, y) — the floor, rising up
  // the sloped walls to their top — and the lowest tool point at (x, y) for which no finger (open
  // to arm.open_width) and not the palm comes within arm.floor_clearance of that surface.
  double surface_z(int bin, double x, double y) const;
  double lowest_tcp_z(int bin, double x, double y, double wrist) const { return lowest_tcp_z(bin, x, y, wrist, config_.arm); }
  double lowest_tcp_z(int bin, double x, double y, double wrist, const ArmMotion& arm) const;
  // Where the guarded descent onto a holdsite may end at the lowest (on its line of sight).
  std::array<double, 3> lowest_point(int bin, const Holdsite& h) const { return lowest_point(bin, h, config_.arm); }
  std::array<double, 3> lowest_point(int bin, const Holdsite& h, const ArmMotion& arm) const;
  // False when the fingertips cannot come within cell.reach_allowance of the surface under the
  // holdsite, or its approach or lowest point is outside the envelope: decided before an attempt.
  bool reachable(int bin, const Holdsite& h) const { return reachable(bin, h, config_.arm); }
  bool reachable(int bin, const Holdsite& h, const ArmMotion& arm) const;
  // On the seam at a wall's foot, its bar along that wall ([cell] seam_band): not tried.
  bool on_seam(int bin, const Holdsite& h) const { return on_seam(bin, h, config_.arm); }
  bool on_seam(int bin, const Holdsite& h, const ArmMotion& arm) const;
  // Ends the session early with `why` (the controller: a camera that keeps sending bad frames).
  void abort(std::int64_t now, const std::string& why) { if (state_ != State::Finished) finish(now, why); }

  // Bumped at every safe point (calibration done, an attempt's outcome, a new load): where a
  // checkpoint is worth writing.
  int epoch() const { return epoch_; }
  CyclePosition position() const;
  // A controller restarted from a checkpoint: the cameras, statistics and position of the dead
  // one. At the first TICK the arm is sent a STOP; a part still held is carried to the bin's
  // receiving site and released (counted as removed at a first attempt), anything else is let go
  // where the hand is; then straight up, HOME, both bins imaged again, and the cycle goes on with
  // `position.bin` (the safe point: whatever the dead controller was in the middle of is redone
  // from a new image).
  void resume(const CameraModel& a, const CameraModel& b, const CycleStats& stats, const CyclePosition& position);
  bool resumed() const { return resumed_; }
  // Loads to work through in this session (holdsited --loads): when both bins are empty and loads
  // remain, the arm goes HOME, the cell is told to RELOAD both bins, the failure memories are
  // cleared and the cycle goes on. 1 (the default): the session ends with the first load.
  void set_loads(int n) { loads_ = n < 1 ? 1 : n; }
  int loads_done() const { return loads_done_; }  // loads emptied (the last one too, once the session finished)
  // The lay-down: a touch this far above the release pose starts it; the step back and the stop
  // ahead of the touch, across the closing direction, in units of that height (the stop is the
  // touch itself). Opened at the touch, on seeds 0-9 and 1000-1009, rods that touched less than
  // 6 cm above it all stayed on the plate (293), those from 6 cm up (held near one end) 9 of 16.
  // Public, with lay_down_path, so that bench/releases.py replays the controller's own path.
  static constexpr double kLayMinHeight = 0.05, kLayBack = 1.5, kLayAhead = 0.0;
  // The lay-down's two moves from `touch`, where the hanging part met the site h above the
  // release height release_z, the wrist at `wrist`: back along u at that height, then across
  // and down to release_z.
  static std::array<std::array<double, 3>, 2> lay_down_path(const std::array<double, 3>& touch, double wrist, double release_z);

 private:
  enum class State {
    Start, Calibrating, StartImages, WaitVision, Approach, Open, Guarded, Deepen, Close, Recover, Lift, Unhook, UnhookLift,
    Transit, ToReceive, Release, ReleaseDropped,
    Retreat, Finished,
    // Both tools: to the tool stand, and the change there, before an attempt with the other tool.
    ToolLetGo, ToStation, ChangeTool,
    // After a resume (see resume()), and between loads.
    Resume, ResumeStopped, ResumeCarryUp, ResumeCarryAcross, ResumeCarryDown, ResumeRelease, ResumeLetGo, ResumeUp, ResumeHome,
    ReloadHome, Reload,
    ToolRise,  // both tools: straight up out of the bin before crossing to the tool stand
    UnhookClose, UnhookCloseLift,  // still jammed after the unhook: the jaws closed, then out once more
    LayBack, LayDown  // the held part touched the site kLayMinHeight or more above the release pose: laid down first
  };
  void resume_step(std::int64_t now);  // the Resume* states
  void reload_step(std::int64_t now);  // the Reload* states
  void restart_images(std::int64_t now, int bin);  // at HOME: image both bins, then work on `bin`
  bool ready_impl(std::int64_t now, std::int64_t* since) const;
  bool held() const;
  bool jaws_closed(double gap) const;     // the jaws' gap is short of [arm] open_width
  std::string install_camera_filters(int bin);  // what bin's camera model sizes; "" or why not
  void command(std::int64_t now, int kind, const std::array<double, 3>& p, double wrist = 0,
               const std::array<double, 3>& dir = {0, 0, -1}, double max_distance = 0, double speed = 0,
               double width = 0, double force = 0, bool abort_on_overload = true);
  // The lay-down's two moves from `touch` at this bin's release pose (lay_down_path).
  std::array<std::array<double, 3>, 2> lay_path(const std::array<double, 3>& touch, double wrist) const;
  void open_jaws(std::int64_t now);  // OPEN to arm.open_width where the hand is
  void go_to_bin(std::int64_t now, int bin);
  void begin_attempt(std::int64_t now);
  // How far the holdsite's line of sight at height z lies beyond the floor's edge along x and y
  // (negative: inside), m; what inside_bin, on_seam and defer_edge_sites measure.
  std::array<double, 2> beyond_floor(int bin, const Holdsite& h, double z) const;
  bool inside_bin(int bin, const Holdsite& h, const ArmMotion& arm) const;
  // Not the seam, inside the bin and within the hand's reach: a site an attempt may be made at.
  bool triable(int bin, const Holdsite& h, const ArmMotion& arm) const {
    return !on_seam(bin, h, arm) && inside_bin(bin, h, arm) && reachable(bin, h, arm);
  }
  // Moves the list's sites within [cell] edge_last of the floor's edge, or beyond it, after the
  // others, each group in its own order.
  void defer_edge_sites(int bin, VisionTask::Result& list) const;
  // The next holdsite into site_ (and its tool into site_tool_): of result_, or with both tools
  // of result_ or cup_result_ as the chooser says; false: none left.
  bool next_site();
  // The index of tool's next holdsite inside the bin and within its reach (those before it are
  // skipped, each remembered as a failure in that tool's memory); -1: none left.
  int peek_site(int tool);
  bool near_failed(const Holdsite& h) const;  // within retry_distance of a failed attempt of this image
  void change_tool(std::int64_t now);  // ToolLetGo, ToStation, ChangeTool
  void attempt_failed(std::int64_t now, int outcome);
  void finish(std::int64_t now, const std::string& failure = "");
  void image_bin(std::int64_t now, int bin);
  // run(): the robot command waited for has ended (finished, or timed out and handled); false:
  // run() stops here (a STOP went out, or the session ended).
  bool command_ended(std::int64_t now);
  // run()'s handlers, one per stage of the cycle; each issues the next command or wait.
  void request_calibration(std::int64_t now);  // at HOME: the target at both heights, both bins
  void calibrate(std::int64_t now);            // both camera models; the first bin images
  void take_holdsites(std::int64_t now);       // a bin's analysis is ready: the first attempt, or the next bin
  void approach(std::int64_t now);             // Approach, Open: over the holdsite, jaws open, then down
  void descent(std::int64_t now);              // Guarded, Deepen: the proximity trip, then close (or fail)
  void close(std::int64_t now);                // closed: lift
  void lift(std::int64_t now);                 // lifted: held, jammed, or empty
  void recover(std::int64_t now);              // Recover, Unhook, UnhookLift, UnhookClose, UnhookCloseLift: out of a jam
  void carry(std::int64_t now);                // Transit, ToReceive: up, across and down to the receiving site
  void release(std::int64_t now);              // Release, ReleaseDropped: the attempt's outcome
  void lift_to_approach(std::int64_t now);     // straight up to arm.approach_z

  ControllerConfig config_;
  VisionTask& vision_;
  RobotPort& port_;
  Trace& trace_;
  CameraModel camera_[2];
  State state_ = State::Start;
  Wait wait_ = Wait::Robot;   // Start runs at the first TICK (see ready())
  int pending_command_ = 0;
  std::int64_t wait_since_ = 0;  // µs: when the current wait began
  std::int64_t deadline_ = 0;    // µs: the current command's timeout
  int pending_kind_ = 0;
  bool stopping_ = false;        // a STOP after a timed-out motion is running
  // A stuck approach: a failed attempt none of whose motions moved the hand (kStill). The cycle
  // backs off from it; kStuckLimit of them in a row, back-offs between, end the session.
  static constexpr double kStill = 0.001;  // m
  static constexpr int kStuckLimit = 6;
  int stuck_ = 0;                // consecutive failed attempts that did not move the hand
  std::array<double, 3> motion_from_{};  // where the hand was when the current MOVE or GUARDED_MOVE went out
  double attempt_travel_ = 0;    // m: the longest motion of the current attempt
  bool attempt_refused_ = false; // a command of the current attempt was refused (STOP_REJECTED)
  std::int64_t command_utime_ = 0;
  RobotState robot_;
  int bin_ = 0;              // bin the arm works on
  int attempt_ = 0;          // 1..3
  int next_site_ = 0;        // index in result_ of the next holdsite to consider
  // Where this image's failed attempts were aimed (robot frame, on the floor plane, m): the next
  // attempt goes first to a site at least [session] retry_distance from all of them.
  std::array<std::array<double, 2>, 3> failed_at_{};
  int failed_count_ = 0;
  static constexpr int kOutsideOnly = 4;
  int outside_only_[2] = {0, 0};  // images in a row whose holdsites all lay outside the bin or out of reach
  int unreachable_in_image_ = 0;   // holdsites of the current image skipped as unreachable
  int image_index_ = -1;     // image whose holdsites are being tried
  VisionTask::Result result_;  // copy of that image's result
  // Both tools ([arm] hand = "both"): the cup's list of the same image, each tool's reach model
  // (config_.arm is the mounted one's), the tool mounted, the session's tally and the last choice.
  bool both_ = false;
  VisionTask::Result cup_result_;
  int next_cup_ = 0;
  ArmMotion tool_arm_[2];
  int mounted_ = 0;
  bool jaws_fit_ = true;  // the jaws close on some part type of the bins (jaws_hold_any); else their sites are not tried
  int site_tool_ = 0;
  std::array<ToolTally, 2> tally_{};
  ToolChoice choice_;
  std::int64_t change_start_ = 0;
  double attempt_change_seconds_ = 0, pending_change_seconds_ = 0;
  AttemptTool attempt_tool() const;
  Holdsite site_;
  std::int64_t attempt_start_ = 0;
  bool startup_ = true;
  bool cycle_counted_ = false;
  // Calibration images received: [bin][plane].
  std::vector<std::uint8_t> calib_[2][2];
  bool calib_have_[2][2] = {{false, false}, {false, false}};
  std::int64_t calib_utime_ = 0;
  int calib_step_ = 0;                              // held-target poses commanded so far (4: both planes, both bins)
  std::array<double, 4> calib_pose_[2][2]{};        // [bin][plane]: reported TCP (x, y, z) and wrist at the picture
  bool preloaded_[2] = {false, false};              // use_calibration()
  std::int64_t last_image_utime_[2] = {-1, -1};
  bool awaiting_image_[2] = {false, false};  // a bin frame was requested and has not arrived
  int consumed_index_[2] = {-1, -1};         // newest image index whose holdsites the arm took
  bool calib_requested_ = false;
  int pending_outcome_ = -1;                 // decided failure, reported after the lift
  int held_at_lift_ = 0, first_held_ = -1;
  double closed_gap_ = -1;  // the jaws' gap when this attempt's CLOSE finished; -1: none (or resumed)
  int transport_retries_ = 0;                // carries stopped on the way (by an overload) and resumed
  std::array<double, 3> lay_touch_{};        // where the held part met the site (LayBack, LayDown)
  std::array<double, 3> stop_position_{};
  CycleStats stats_;
  int epoch_ = 0;
  bool resumed_ = false;
  int loads_ = 1, loads_done_ = 0;
  bool releasing_ = false;
  bool reloading_ = false;
  int reload_command_ = 0;
  void reloaded();  // the cell has loaded both bins again: a new pile in each
  // The wrist angle at the release pose nearest `wrist` ([arm] release_wrist_deg).
  double release_wrist(double wrist) const;
  void count_success(int attempt);  // the statistics of a part delivered to its site
  void delivered(std::int64_t now);  // the part being released has left the hand at its site: counted, grasp_result
};

}  // namespace holdsite
