// The dual-bin cycle (the paper's Fig. 13) as the arm task, and the controller that runs it and
// the vision task under the executive, talking to the cell only through messages.
//
// Key poses (robot frame, m): HOME between the bins, clear of both cameras' views; above each
// holdsite at approach_z on its line of sight; the receiving site of each bin (clear of both
// views). The arm picks from bin X with X's holdsites while the vision analyses bin Y's newest
// image, then they swap:
//
//   start: HOME, calibrate both cameras (target at two heights), image A and B, analyse A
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
#include <functional>
#include <map>
#include <string>
#include <vector>

#include "holdsite/camera_model.hpp"
#include "holdsite/executive.hpp"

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
  std::string vision_method = "pj";  // [detector] method: "pj", or the baselines "blind", "brightest"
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
  void validate() const;
};

// Parses the controller's TOML file (one table per struct above: [detector], [memory], [cpu],
// [executive], [cell], [arm], [calibration], [session]); unknown keys and bad values throw
// ConfigError naming the key and `source`. Only the TOML the keys need: numbers, booleans,
// strings, arrays of numbers, # comments.
ControllerConfig parse_controller_config(const std::string& toml_text, const std::string& source = "config");
// Every key with its default and meaning, as TOML (holdsited --print-config, docs/cli.md).
std::string describe_controller_config();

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
  std::int64_t arm_utime = 0;      // µs the arm spent executing commands
  std::int64_t start_utime = -1;   // µs when the session proper began (first bin image)
  std::int64_t end_utime = 0;      // µs when it finished
  bool bin_empty[2] = {false, false};
  bool finished = false;
  std::string failure;       // why the session stopped early ("" if it did not)
};

// The outgoing side the arm task uses: messages only (the controller publishes them).
class RobotPort {
 public:
  virtual ~RobotPort() = default;
  virtual int send_command(int kind, const std::array<double, 3>& position, double wrist,
                           const std::array<double, 3>& direction, double max_distance, double speed, double width,
                           double force) = 0;
  virtual int request_image(int bin, int kind, double calibration_z) = 0;
  virtual void grasp_result(int bin, int image_index, int attempt, int outcome, const Holdsite& h,
                            const std::array<double, 3>& stop_position, int num_parts, int part_id,
                            std::int64_t attempt_utime) = 0;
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
  int num_held = 0;
  int first_held = -1;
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
  const CameraModel& camera(int bin) const { return camera_[bin]; }
  // Replaces a bin's camera model (tests: a deliberately wrong model must make grasps fail).
  void set_camera(int bin, const CameraModel& m) { camera_[bin] = m; }
  bool calibrated(int bin) const { return camera_[bin].valid(); }
  int current_bin() const { return bin_; }
  // Robot-frame geometry of a holdsite under a bin's camera model.
  double wrist_for(int bin, const Holdsite& h) const;
  // Footprint of a bin's camera view on the floor and the upper plane, m: {xmin, ymin, xmax, ymax}.
  std::array<double, 4> view_box(int bin) const;
  bool clear_of_view(int bin, const std::array<double, 3>& p) const;
  // Ends the session early with `why` (the controller: a camera that keeps sending bad frames).
  void abort(std::int64_t now, const std::string& why) { if (state_ != State::Finished) finish(now, why); }

 private:
  enum class State {
    Start, Calibrating, StartImages, WaitVision, Approach, Open, Guarded, Deepen, Close, Recover, Lift, Unhook, UnhookLift,
    Transit, ToReceive, Release, ReleaseDropped,
    Retreat, Finished
  };
  bool ready_impl(std::int64_t now, std::int64_t* since) const;
  bool held() const;
  void command(std::int64_t now, int kind, const std::array<double, 3>& p, double wrist = 0,
               const std::array<double, 3>& dir = {0, 0, -1}, double max_distance = 0, double speed = 0,
               double width = 0, double force = 0);
  void open_jaws(std::int64_t now);  // OPEN to arm.open_width where the hand is
  void go_to_bin(std::int64_t now, int bin);
  void begin_attempt(std::int64_t now);
  bool inside_bin(int bin, const Holdsite& h) const;
  bool next_site();  // the next holdsite of result_ inside the bin into site_; false: none left
  void attempt_failed(std::int64_t now, int outcome);
  void finish(std::int64_t now, const std::string& failure = "");
  void image_bin(std::int64_t now, int bin);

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
  int stuck_ = 0;                // consecutive failed attempts that did not move the hand
  std::array<double, 3> last_fail_position_{};
  std::int64_t command_utime_ = 0;
  RobotState robot_;
  int bin_ = 0;              // bin the arm works on
  int attempt_ = 0;          // 1..3
  int next_site_ = 0;        // index in result_ of the next holdsite to consider
  static constexpr int kOutsideOnly = 4;
  int outside_only_[2] = {0, 0};  // images in a row whose holdsites all lay outside the bin
  int image_index_ = -1;     // image whose holdsites are being tried
  VisionTask::Result result_;  // copy of that image's result
  Holdsite site_;
  std::int64_t attempt_start_ = 0;
  bool startup_ = true;
  bool cycle_counted_ = false;
  // Calibration images received: [bin][plane].
  std::vector<std::uint8_t> calib_[2][2];
  bool calib_have_[2][2] = {{false, false}, {false, false}};
  std::int64_t calib_utime_ = 0;
  std::int64_t last_image_utime_[2] = {-1, -1};
  bool awaiting_image_[2] = {false, false};  // a bin frame was requested and has not arrived
  int consumed_index_[2] = {-1, -1};         // newest image index whose holdsites the arm took
  bool calib_requested_ = false;
  int pending_outcome_ = -1;                 // decided failure, reported after the lift
  int held_at_lift_ = 0, first_held_ = -1;
  int transport_retries_ = 0;                // carries stopped on the way (by an overload) and resumed
  std::array<double, 3> stop_position_{};
  CycleStats stats_;
};

// The controller: subscribes to the cell's messages, runs the executive on each TICK, and
// publishes commands, camera requests, results, statistics and the next GRANT.
//
// Faults it survives (docs/faults.md): undecodable or inconsistent messages are ignored and
// counted; a TICK is acted on only with the status of the same sequence and every frame the
// cell says it sent; a repeated TICK makes it send again this round's commands, the camera
// requests still unanswered and the GRANT (all idempotent at the cell); bad frames (blank,
// saturated, wrong size, missing) are refused and requested again, up to
// kMaxBadFrames in a row per bin; a cell silent for cell_timeout is reported (it never commands
// without a TICK) and picked up again when it is back.
class Transport;
class Controller final : public RobotPort {
 public:
  static constexpr int kMaxBadFrames = 3;       // bad frames in a row per bin before the session fails
  // Repeats of a request the cell answered but whose frame never came: enough that a lossy link
  // (measured: 20 % drops) does not pass for a missing frame, few enough to cost only milliseconds.
  static constexpr int kFrameRetries = 10;

  Controller(const ControllerConfig& config, Transport& transport, std::size_t trace_capacity = 1u << 20);
  ~Controller() override;

  bool finished() const { return finished_; }
  const CycleStats& stats() const { return cycle_.stats(); }
  const Trace& trace() const { return trace_; }
  Cycle& cycle() { return cycle_; }
  const VisionTask& vision() const { return vision_; }
  const Executive& executive() const { return executive_; }
  std::int64_t now() const { return executive_.now(); }
  std::int64_t grants() const { return grant_seq_; }
  const std::string& error() const { return error_; }
  double vision_seconds() const { return static_cast<double>(vision_.total_utime()) * 1e-6; }

  // Fault counters (also in HOLDSITE_STATS).
  int ignored_messages() const { return ignored_; }
  int bad_frames() const { return bad_frames_; }
  int retransmits() const { return retransmits_; }
  int cell_outages() const { return outages_; }
  bool cell_lost() const { return cell_lost_; }
  bool cell_seen() const { return last_cell_wall_us_ >= 0; }
  // The sim's heartbeat says it has ended (it got our final statistics, or was stopped).
  bool cell_finished() const { return cell_finished_; }
  // Every line the controller had to say about a fault, oldest first (also sent to the logger).
  const std::vector<std::string>& notices() const { return notices_; }
  void set_logger(std::function<void(const std::string&)> log) { logger_ = std::move(log); }

  // Wall-clock health check (the daemon's loop calls it): a cell silent for longer than
  // `timeout_s` is reported once, with a STATS message, until it speaks again.
  void poll(double timeout_s);
  // SIGINT/SIGTERM: at the next TICK, STOP the arm and grant the cell time to bring it to rest;
  // arm_stopped() once the cell reports the STOP done. No further commands.
  void request_stop(const std::string& why);
  bool arm_stopped() const { return arm_stopped_; }
  // The final statistics, once more (a clean exit after request_stop).
  void publish_final_stats();

  int send_command(int kind, const std::array<double, 3>& position, double wrist, const std::array<double, 3>& direction,
                   double max_distance, double speed, double width, double force) override;
  int request_image(int bin, int kind, double calibration_z) override;
  void grasp_result(int bin, int image_index, int attempt, int outcome, const Holdsite& h,
                    const std::array<double, 3>& stop_position, int num_parts, int part_id,
                    std::int64_t attempt_utime) override;

 private:
  void on_clock(const std::uint8_t* data, std::size_t size);
  void on_status(const std::uint8_t* data, std::size_t size);
  void on_image(const std::uint8_t* data, std::size_t size);
  void on_heartbeat(const std::uint8_t* data, std::size_t size);
  void publish_results(std::int64_t now, bool force_stats = false);
  void publish_grant(std::int64_t until, bool stop_on_event);
  void resend_round();
  void bad_frame(int bin, int kind, double calibration_z, const std::string& why);
  void ignored(const char* channel, const std::string& why);
  void notice(const std::string& line);
  void cell_alive();

  struct Request {
    std::vector<std::uint8_t> bytes;
    int bin = 0, kind = 0;
    double calibration_z = 0;
    int repeats = 0;  // times sent again because the cell said it answered and nothing came
  };

  ControllerConfig config_;
  Transport& transport_;
  Trace trace_;
  VisionTask vision_;
  Cycle cycle_;
  Executive executive_;
  int next_command_ = 1, next_request_ = 1;
  std::int64_t grant_seq_ = 0;
  std::int64_t last_tick_seq_ = -1;
  std::int64_t last_grant_until_ = 0;
  bool last_grant_stop_ = true;
  bool finished_ = false;
  std::int64_t published_done_[2] = {-1, -1};
  int published_cycles_ = -1;
  bool final_stats_published_ = false;
  int last_done_traced_ = 0;
  int zero_grants_ = 0;
  std::string error_;
  // Lossy transports.
  std::vector<std::vector<std::uint8_t>> round_commands_;  // commands sent since the last TICK acted on
  std::map<int, Request> outstanding_;                     // camera requests not answered yet
  RobotState status_;
  std::int64_t status_seq_ = -1;
  bool have_status_ = false;
  int bad_in_row_[2] = {0, 0};
  int ignored_ = 0, bad_frames_ = 0, retransmits_ = 0, outages_ = 0;
  std::map<std::string, int> ignored_by_channel_;
  bool cell_lost_ = false;
  std::int64_t last_cell_wall_us_ = -1;  // steady clock, µs: last message from the cell
  std::vector<std::string> notices_;
  std::function<void(const std::string&)> logger_;
  std::string stop_why_;
  int stop_command_ = 0;
  bool arm_stopped_ = false;
  int fresh_ticks_ = 0;
  bool cell_finished_ = false;
  int last_refusal_logged_ = 0;
};

}  // namespace holdsite
