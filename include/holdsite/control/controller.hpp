// The controller: the vision task and the dual-bin cycle under the executive, on a transport.
#pragma once

#include <array>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <string>
#include <utility>
#include <vector>

#include "holdsite/control/calibration_file.hpp"
#include "holdsite/control/controller_config.hpp"
#include "holdsite/control/cycle.hpp"
#include "holdsite/control/executive.hpp"
#include "holdsite/control/vision_task.hpp"
#include "holdsite/units.hpp"

namespace holdsite {

class Transport;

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
  double vision_seconds() const { return utime_to_seconds(vision_.total_utime()); }

  // The calibration file of both cameras' current models (holdsite calibrate writes it): the
  // camera each belongs to as the cell described it (camera_info_t), the date now. Throws
  // CalibrationError before both cameras are calibrated.
  std::string calibration_text() const;
  // Both cameras' models from a calibration file (the constructor does it for [calibration]
  // file; a harness that calibrated in-process passes its own), before the first TICK. Throws
  // ConfigError naming `source` when its image size is not the configured one; a camera whose
  // camera_info_t then differs from the file's ends the session with the reason.
  void use_calibration(const CalibrationFile& file, const std::string& source);
  // [calibration] file of `config`, read and checked against its image size (ConfigError naming
  // the file otherwise): what the constructor loads, for a daemon to check before it starts.
  static CalibrationFile read_calibration(const ControllerConfig& config);
  // The cell's description of bin's camera, from its last camera_info_t ("" / 0: none yet).
  const std::string& camera_fingerprint(int bin) const { return camera_fingerprint_[bin]; }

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
  // `timeout_s` is reported once, with a STATS message, until it speaks again. Also poll_external().
  void poll(double timeout_s);

  // [vision] source = "external" (external_vision.hpp): null otherwise.
  const ExternalVision* external() const { return external_.get(); }
  // An answer is awaited, so the cell's clock is held (the TICK is answered when it comes).
  bool awaiting_external() const { return external_ && external_->awaiting(); }
  // Skips the frames whose answer has not come within [vision] external_budget_seconds (a new
  // frame is asked for, as for a bad frame), then acts on a held TICK. A harness calls it while
  // its bus is idle; poll() does too.
  void poll_external();
  // SIGINT/SIGTERM: at the next TICK, STOP the arm and grant the cell time to bring it to rest;
  // arm_stopped() once the cell reports the STOP done. No further commands.
  void request_stop(const std::string& why);
  bool arm_stopped() const { return arm_stopped_; }
  // The final statistics, once more (a clean exit after request_stop).
  void publish_final_stats();

  // Checkpoints (docs/faults.md, "The controller killed and restarted"). With a path set, the
  // state a restarted controller needs — both camera models, both failure memories, the cycle's
  // position, the statistics and the ids of the protocol — is written there at every safe point
  // of the cycle (after calibration and after each attempt), atomically (a temporary file, then
  // rename), so a kill at any moment leaves the last whole checkpoint.
  // Not with both tools: the checkpoint does not hold the mounted tool nor the cup's memory.
  void set_checkpoint(const std::string& path);
  void write_checkpoint(const std::string& path) const;
  // Continues the session checkpointed in `path`: at the first TICK it adopts the cell's
  // sequence and ids, then the cycle resumes at its safe point (Cycle::resume). Throws
  // ConfigError naming the file and the line when it cannot be read or does not fit this
  // configuration.
  void resume_from(const std::string& path);
  int resumes() const { return resumes_; }
  int checkpoints_written() const { return checkpoints_; }

  int send_command(int kind, const std::array<double, 3>& position, double wrist, const std::array<double, 3>& direction,
                   double max_distance, double speed, double width, double force, bool abort_on_overload) override;
  int request_image(int bin, int kind, double calibration_z) override;
  void grasp_result(int bin, int image_index, int attempt, int outcome, const Holdsite& h,
                    const std::array<double, 3>& stop_position, int num_parts, int part_id,
                    std::int64_t attempt_utime, const AttemptTool& tool) override;
  void skipped(int bin, int image_index, int reason, const Holdsite& h) override;

 private:
  void on_clock(const std::uint8_t* data, std::size_t size);
  void on_status(const std::uint8_t* data, std::size_t size);
  // `camera_channel`: the channel it came on (each counts its own ignored messages).
  void on_image(const char* camera_channel, const std::uint8_t* data, std::size_t size);
  void on_heartbeat(const std::uint8_t* data, std::size_t size);
  // Which camera took the next frame; refuses a loaded calibration file made for another.
  void on_camera_info(const std::uint8_t* data, std::size_t size);
  // An external vision node's answer for `bin` (HOLDSITE_EXT_VISION_A/B).
  void on_ext_vision(int bin, const std::uint8_t* data, std::size_t size);
  // The TICK held while an answer was awaited, acted on now (if there is one).
  void release_held_tick();
  // A frame without a usable answer: a new one is asked for, up to kMaxBadFrames in a row per bin.
  void skip_external(int bin, const std::string& why);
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
  std::unique_ptr<ExternalVision> external_;  // [vision] source = "external"
  std::vector<std::uint8_t> held_tick_;         // a TICK not acted on while an answer is awaited
  int ext_skips_in_row_[2] = {0, 0};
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
  CalibrationFile calibration_;          // [calibration] file, when given
  std::string calibration_source_;
  bool have_calibration_file_ = false;
  bool calibration_refused_ = false;
  bool camera_refused_ = false;          // the cell's cameras are not of [camera] kind
  std::vector<std::uint16_t> heights_;   // a depth frame as height counts (depth.hpp), for the vision task
  bool hand_refused_ = false;            // the cell's hand (arm_status_t.hand) is not [arm] hand
  std::string camera_fingerprint_[2];
  std::array<int, 2> camera_size_[2]{};
  std::string checkpoint_path_;
  // While the tasks run in a round, commands and camera requests wait here (in order) and go out
  // after that round's checkpoint (emit()).
  void emit(const char* channel, const std::vector<std::uint8_t>& bytes);
  bool holding_ = false;
  std::vector<std::pair<const char*, std::vector<std::uint8_t>>> outbox_;
  int checkpoint_epoch_ = 0;
  mutable int checkpoints_ = 0;
  bool resuming_ = false;  // resumed, and the cell's TICK not adopted yet
  int resumes_ = 0;        // restarts of this session so far (this one included)
};

}  // namespace holdsite
