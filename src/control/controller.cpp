#include <algorithm>
#include <chrono>
#include <cmath>

#include <holdsite/arm_command_t.hpp>
#include <holdsite/arm_status_t.hpp>
#include <holdsite/camera_info_t.hpp>
#include <holdsite/camera_request_t.hpp>
#include <holdsite/clock_t.hpp>
#include <holdsite/cycle_stats_t.hpp>
#include <holdsite/grasp_result_t.hpp>
#include <holdsite/holdsite_skip_t.hpp>
#include <holdsite/heartbeat_t.hpp>
#include <holdsite/holdsite_list_t.hpp>
#include <holdsite/image_t.hpp>

#include "holdsite/control/controller.hpp"
#include "holdsite/error.hpp"
#include "holdsite/models.hpp"
#include "holdsite/vision/depth.hpp"
#include "holdsite/vision/proposer.hpp"
#include "holdsite/transport/transport.hpp"
#include "holdsite/units.hpp"

namespace holdsite {

namespace {
std::int64_t steady_us() {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

const char* bin_name(int b) { return b ? "B" : "A"; }

// Why `data` is not a Msg: the fingerprint (first 8 bytes) tells a foreign type from a damaged one.
template <typename Msg>
std::string why_undecodable(const std::uint8_t* data, std::size_t size, const char* type) {
  if (size < 8) return std::to_string(size) + " bytes: too short for any LCM message (expected a " + type + ")";
  std::uint64_t h = 0;
  for (int i = 0; i < 8; ++i) h = (h << 8) | data[i];
  if (h != static_cast<std::uint64_t>(Msg::getHash())) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "fingerprint 0x%016llx is not %s's 0x%016llx (a foreign type, or garbage)",
                  static_cast<unsigned long long>(h), type, static_cast<unsigned long long>(Msg::getHash()));
    return buf;
  }
  return std::to_string(size) + " bytes with " + type + "'s fingerprint that do not decode (truncated or damaged)";
}
}  // namespace

Controller::Controller(const ControllerConfig& config, Transport& transport, std::size_t trace_capacity)
    : config_((config.validate(), config)),
      transport_(transport),
      trace_(trace_capacity),
      vision_(config.detector, config.memory, config.cpu, config.image_width, config.image_height, trace_,
              config.vision_method, 1, config.rescore, config.camera_kind, config.arm.both()),
      // [detector] S, not the rescoring stage's candidates: the node's sites are not rescored.
      external_(config.external.enabled ? std::make_unique<ExternalVision>(config.external, config.image_width, config.image_height,
                                                                           config.detector.S)
                                        : nullptr),
      cycle_(config_, vision_, *this, trace_),
      executive_(cycle_, vision_, trace_, config.executive) {
  // The file first: a constructor that throws must not leave callbacks on the transport.
  if (!config_.calibration.file.empty()) use_calibration(read_calibration(config_), config_.calibration.file);
  transport_.subscribe_raw(channel::kClock, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_clock(d, n); });
  transport_.subscribe_raw(channel::kArmStatus, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_status(d, n); });
  for (const char* ch : channel::kCamera)
    transport_.subscribe_raw(ch, [this, ch](const std::string&, const std::uint8_t* d, std::size_t n) { on_image(ch, d, n); });
  transport_.subscribe_raw(channel::kHeartbeat, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_heartbeat(d, n); });
  transport_.subscribe_raw(channel::kCameraInfo, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_camera_info(d, n); });
  if (external_) {
    vision_.use_external(external_.get());
    for (int b = 0; b < 2; ++b)
      transport_.subscribe_raw(channel::kExtVision[b], [this, b](const std::string&, const std::uint8_t* d, std::size_t n) { on_ext_vision(b, d, n); });
  }
}

CalibrationFile Controller::read_calibration(const ControllerConfig& config) {
  CalibrationFile f = CalibrationFile::read(config.calibration.file);
  for (int b = 0; b < 2; ++b) {
    const std::string why = f.mismatch(b, config.image_width, config.image_height, "");
    if (!why.empty())
      throw ConfigError("calibration file " + config.calibration.file + " does not fit: " + why + " ([session] image_width, image_height)");
  }
  return f;
}

void Controller::use_calibration(const CalibrationFile& file, const std::string& source) {
  if (executive_.now() > 0 || last_tick_seq_ >= 0) throw ConfigError("calibration file " + source + ": a session already under way cannot change its calibration");
  for (int b = 0; b < 2; ++b) {
    const std::string why = file.mismatch(b, config_.image_width, config_.image_height, "");
    if (!why.empty()) throw ConfigError("calibration file " + source + " does not fit: " + why + " ([session] image_width, image_height)");
  }
  calibration_ = file;
  calibration_source_ = source;
  have_calibration_file_ = true;
  for (int b = 0; b < 2; ++b) cycle_.use_calibration(b, file.camera[b].model);
}

void Controller::on_camera_info(const std::uint8_t* data, std::size_t size) {
  holdsite::camera_info_t m{};
  if (!decode(data, size, m) || (m.bin != 0 && m.bin != 1)) return ignored(channel::kCameraInfo, "undecodable, or not bin A or B");
  camera_fingerprint_[m.bin] = m.pose_fingerprint;
  camera_size_[m.bin] = {m.width, m.height};
  if (!have_calibration_file_ || calibration_refused_) return;
  // The camera's identity only: a frame of another size is a bad frame (refused and asked for
  // again, on_image), and a camera really set to another size has another fingerprint.
  const auto& cam = calibration_.camera[m.bin];
  const std::string why = calibration_.mismatch(m.bin, cam.width, cam.height, m.pose_fingerprint);
  if (why.empty()) return;
  // Lines of sight from another camera's model would send the hand to the wrong places.
  calibration_refused_ = true;
  const std::string what = "calibration file " + calibration_source_ + " is not for this cell's camera: " + why +
                           "; calibrate again (holdsite calibrate)";
  notice(what);
  cycle_.abort(executive_.now(), what);
}

std::string Controller::calibration_text() const {
  CalibrationFile f;
  f.date = utc_now_iso8601();
  for (int b = 0; b < 2; ++b) {
    const CameraModel& m = cycle_.camera(b);
    if (!m.valid()) throw CalibrationError(std::string("camera ") + (b ? "B" : "A") + " is not calibrated yet");
    f.camera[b].model = m;
    f.camera[b].width = camera_size_[b][0] ? camera_size_[b][0] : config_.image_width;
    f.camera[b].height = camera_size_[b][1] ? camera_size_[b][1] : config_.image_height;
    f.camera[b].pose_fingerprint = camera_fingerprint_[b];
  }
  return f.to_text();
}

Controller::~Controller() = default;

void Controller::set_checkpoint(const std::string& path) {
  if (config_.arm.both() && !path.empty())
    throw ConfigError("[arm] hand = \"both\" with a checkpoint (holdsited --checkpoint): a checkpoint holds neither the tool "
                      "mounted nor the cup's failure memory; run without one, or with one hand");
  checkpoint_path_ = path;
}

void Controller::notice(const std::string& line) {
  if (notices_.size() < 1000) notices_.push_back(line);
  if (logger_) logger_(line);
}

void Controller::ignored(const char* ch, const std::string& why) {
  ++ignored_;
  const int n = ++ignored_by_channel_[ch];
  // A flood must not drown the log: the first few, then every hundredth.
  if (n <= 5 || n % 100 == 0)
    notice(std::string("ignored a message on ") + ch + ": " + why + " (" + std::to_string(n) + " on this channel so far)");
}

void Controller::cell_alive() {
  const std::int64_t now = steady_us();
  if (cell_lost_) {
    cell_lost_ = false;
    char buf[200];
    std::snprintf(buf, sizeof buf, "the cell is back after %.1f s of silence; resuming in lockstep from TICK %lld",
                  utime_to_seconds(now - last_cell_wall_us_), static_cast<long long>(last_tick_seq_));
    notice(buf);
    last_cell_wall_us_ = now;
    publish_results(executive_.now(), true);
    return;
  }
  last_cell_wall_us_ = now;
}

void Controller::poll(double timeout_s) {
  poll_external();
  if (finished_ || cell_lost_ || last_cell_wall_us_ < 0) return;
  const double silent = utime_to_seconds(steady_us() - last_cell_wall_us_);
  if (silent <= timeout_s) return;
  cell_lost_ = true;
  ++outages_;
  char buf[260];
  std::snprintf(buf, sizeof buf,
                "the cell has been silent for %.1f s (no TICK, status or heartbeat; last TICK %lld at t = %.3f s): "
                "holding every command until it is back",
                silent, static_cast<long long>(last_tick_seq_), utime_to_seconds(executive_.now()));
  notice(buf);
  publish_results(executive_.now(), true);
}

void Controller::emit(const char* channel, const std::vector<std::uint8_t>& bytes) {
  if (holding_) outbox_.emplace_back(channel, bytes);
  else transport_.publish_raw(channel, bytes.data(), bytes.size());
}

int Controller::send_command(int kind, const std::array<double, 3>& position, double wrist,
                             const std::array<double, 3>& direction, double max_distance, double speed, double width,
                             double force, bool abort_on_overload) {
  holdsite::arm_command_t c{};
  c.utime = executive_.now();
  c.command_id = next_command_++;
  c.kind = static_cast<std::int8_t>(kind);
  for (int i = 0; i < 3; ++i) c.position[i] = position[static_cast<std::size_t>(i)], c.direction[i] = direction[static_cast<std::size_t>(i)];
  c.wrist_rad = wrist;
  c.max_distance = max_distance;
  c.max_speed = speed;
  c.gripper_width = width;
  c.gripper_force = force;
  c.abort_on_overload = abort_on_overload;
  round_commands_.push_back(encode(c));
  emit(channel::kArmCommand, round_commands_.back());
  return c.command_id;
}

int Controller::request_image(int bin, int kind, double calibration_z) {
  holdsite::camera_request_t r{};
  r.utime = executive_.now();
  r.request_id = next_request_++;
  r.bin = static_cast<std::int8_t>(bin);
  r.kind = static_cast<std::int8_t>(kind);
  r.calibration_z = calibration_z;
  Request& q = outstanding_[r.request_id];
  q.bytes = encode(r);
  q.bin = bin, q.kind = kind, q.calibration_z = calibration_z;
  emit(channel::kCameraRequest, q.bytes);
  return r.request_id;
}

void Controller::grasp_result(int bin, int image_index, int attempt, int outcome, const Holdsite& h,
                              const std::array<double, 3>& stop_position, int num_parts, int part_id,
                              std::int64_t attempt_utime, const AttemptTool& tool) {
  holdsite::grasp_result_t g{};
  g.utime = executive_.now();
  g.bin = static_cast<std::int8_t>(bin);
  g.image_index = image_index;
  g.attempt = static_cast<std::int8_t>(attempt);
  g.outcome = static_cast<std::int8_t>(outcome);
  g.x_px = h.cx;
  g.y_px = h.cy;
  g.angle_rad = deg_to_rad(h.angle_deg);
  for (int i = 0; i < 3; ++i) g.stop_position[i] = stop_position[static_cast<std::size_t>(i)];
  g.num_parts = static_cast<std::int16_t>(num_parts);
  g.part_id = part_id;
  g.attempt_utime = attempt_utime;
  g.tool = tool.tool;
  if (tool.chosen) {
    for (int t = 0; t < 2; ++t) {
      g.tools.push_back(models::kChangerTools[t]->name);
      g.rates.push_back(tool.rate[static_cast<std::size_t>(t)]);
      g.parts_per_second.push_back(tool.value[static_cast<std::size_t>(t)]);
    }
  }
  g.num_tools = static_cast<std::int8_t>(g.tools.size());
  g.change_seconds = tool.change_seconds;
  transport_.publish(channel::kGrasp, g);
}

void Controller::skipped(int bin, int image_index, int reason, const Holdsite& h) {
  holdsite::holdsite_skip_t k{};
  k.utime = executive_.now();
  k.bin = static_cast<std::int8_t>(bin);
  k.image_index = image_index;
  k.reason = static_cast<std::int8_t>(reason);
  k.x_px = h.cx;
  k.y_px = h.cy;
  k.angle_rad = deg_to_rad(h.angle_deg);
  transport_.publish(channel::kSkip, k);
}

void Controller::publish_grant(std::int64_t until, bool stop_on_event) {
  holdsite::clock_t c{};
  c.utime = executive_.now();
  c.kind = holdsite::clock_t::GRANT;
  c.sequence = grant_seq_;
  c.until_utime = until;
  c.stop_on_event = stop_on_event;
  c.step_utime = 0;
  c.command_id = next_command_ - 1;
  c.request_id = next_request_ - 1;
  transport_.publish(channel::kClock, c);
}

void Controller::resend_round() {
  // Everything the cell may have missed since the TICK we last acted on; all of it is idempotent
  // there (ids), so a repeat that was not needed costs nothing.
  ++retransmits_;
  for (const auto& b : round_commands_) transport_.publish_raw(channel::kArmCommand, b.data(), b.size());
  for (const auto& [id, q] : outstanding_) transport_.publish_raw(channel::kCameraRequest, q.bytes.data(), q.bytes.size());
  publish_grant(last_grant_until_, last_grant_stop_);
}

void Controller::request_stop(const std::string& why) {
  if (stop_why_.empty()) stop_why_ = why.empty() ? "stopped" : why;
}

void Controller::publish_final_stats() {
  if (!stop_why_.empty()) cycle_.abort(executive_.now(), stop_why_);
  publish_results(executive_.now(), true);
}

void Controller::on_clock(const std::uint8_t* data, std::size_t size) {
  holdsite::clock_t c{};
  if (!decode(data, size, c)) return ignored(channel::kClock, why_undecodable<holdsite::clock_t>(data, size, "clock_t"));
  if (c.kind == holdsite::clock_t::GRANT) return;  // ours (multicast loops back), or another controller's
  if (c.kind != holdsite::clock_t::TICK) return ignored(channel::kClock, "clock_t of unknown kind " + std::to_string(c.kind));
  cell_alive();
  if (finished_) {
    // The cell may have missed the last statistics (it ends on them): say it again.
    if (c.sequence >= last_tick_seq_) publish_results(executive_.now(), true);
    return;
  }
  if (resuming_) {
    // A restarted controller: the cell is where the dead one left it. Take up its sequence and
    // ids (it may have executed commands and served requests made after the checkpoint) once the
    // status of this TICK is here; the cell repeats its TICK until then.
    if (!have_status_ || status_seq_ != c.sequence) return;
    resuming_ = false;
    grant_seq_ = c.sequence;
    last_tick_seq_ = c.sequence - 1;
    // The cell's own: it may have executed commands and served requests made after the checkpoint,
    // and a command or request the dead one numbered but never sent (killed between writing its
    // checkpoint and sending the round) must not leave a gap, which the cell, executing in id
    // order, would wait on for ever.
    next_command_ = c.command_id + 1;
    next_request_ = c.request_id + 1;
    last_done_traced_ = status_.command_id;
    char buf[260];
    std::snprintf(buf, sizeof buf,
                  "resumed the session (restart %d) at TICK %lld, t = %.3f s: stopping the arm, then a safe point "
                  "(a held part carried to its site, anything else let go; HOME; both bins imaged again)",
                  resumes_, static_cast<long long>(c.sequence), utime_to_seconds(c.utime));
    notice(buf);
  }
  if (c.sequence == 0 && last_tick_seq_ >= 2) {
    // A cell that starts again from TICK 0 has a new world, not the one this session calibrated
    // and picked from (a stray old datagram is one message; a restarted cell repeats it).
    if (++fresh_ticks_ >= 3) {
      char buf[300];
      std::snprintf(buf, sizeof buf,
                    "the cell started again from its beginning (TICK 0) while this session was at TICK %lld, t = %.3f s: "
                    "its world is not the one this session calibrated and picked from (restart it with --journal FILE --resume)",
                    static_cast<long long>(last_tick_seq_), utime_to_seconds(executive_.now()));
      error_ = buf;
      finished_ = true;
    }
    return;
  }
  if (c.sequence < last_tick_seq_) return;  // a stale repeat
  if (c.sequence == last_tick_seq_) return resend_round();  // the cell did not get (all of) our answer
  if (c.sequence != grant_seq_) return;  // answers a grant we did not send (another controller)
  if (!have_status_ || status_seq_ != c.sequence) {
    // The status of this TICK was lost or is late: the cell repeats its state on a repeated GRANT.
    ++retransmits_;
    return publish_grant(last_grant_until_, last_grant_stop_);
  }
  bool waiting_for_frames = false;
  for (auto it = outstanding_.begin(); it != outstanding_.end() && it->first <= c.request_id;) {
    // The cell answered this request, and the frame is not here: lost, or never sent.
    waiting_for_frames = true;
    if (++it->second.repeats > kFrameRetries) {
      const Request q = it->second;
      const int id = it->first;
      it = outstanding_.erase(it);
      bad_frame(q.bin, q.kind, q.calibration_z,
                "no frame arrived for request " + std::to_string(id) + " (asked " + std::to_string(kFrameRetries + 1) + " times): missing");
      continue;
    }
    ++retransmits_;
    transport_.publish_raw(channel::kCameraRequest, it->second.bytes.data(), it->second.bytes.size());
    ++it;
  }
  if (waiting_for_frames) {
    ++retransmits_;
    return publish_grant(last_grant_until_, last_grant_stop_);
  }
  if (awaiting_external() && stop_why_.empty() && !cycle_.stats().finished && cycle_.stats().failure.empty()) {
    // An external node is analysing a frame: no simulated time passes until its answer is here
    // (its measured time is then charged like a slice), so this TICK waits for it (or for the
    // budget: poll_external). The cell repeats its TICK meanwhile; the newest is kept.
    held_tick_.assign(data, data + size);
    return;
  }
  held_tick_.clear();
  last_tick_seq_ = c.sequence;
  round_commands_.clear();
  cycle_.on_status(status_);
  if (status_.done && status_.command_id > 0 && status_.command_id != last_done_traced_) {
    // One ArmDone per command, at the time it finished (the status repeats at every TICK).
    last_done_traced_ = status_.command_id;
    trace_.add(status_.done_utime, TaskId::Arm, EventKind::ArmDone, cycle_.current_bin(), status_.stop_reason);
  }
  if (!stop_why_.empty()) {
    // Stopping: one STOP, then time for the robot to come to rest; nothing else is commanded.
    if (stop_command_ == 0) {
      stop_command_ = send_command(holdsite::arm_command_t::STOP, status_.position, 0, {0, 0, -1}, 0, 0, 0, 0, true);
    } else if (status_.command_id == stop_command_ && status_.done) {
      arm_stopped_ = true;
      finished_ = true;
      cycle_.abort(c.utime, stop_why_);
      publish_results(c.utime, true);
      return;
    }
    ++grant_seq_;
    last_grant_until_ = c.utime + 500'000;
    last_grant_stop_ = true;
    return publish_grant(last_grant_until_, last_grant_stop_);
  }
  // What the tasks command in this round leaves only after the checkpoint that accounts for it:
  // a controller killed in between must not resume from a state before a command the cell then
  // carries out (the OPEN at the site: the part delivered, the count lost).
  Grant g;
  {
    holding_ = true;
    struct Release {
      bool& h;
      ~Release() { h = false; }
    } release{holding_};
    g = executive_.step(c.utime, c.step_utime);
  }
  publish_results(executive_.now());
  if (!checkpoint_path_.empty() && cycle_.epoch() != checkpoint_epoch_ && !cycle_.stats().finished && cycle_.stats().failure.empty()) {
    checkpoint_epoch_ = cycle_.epoch();
    try {
      write_checkpoint(checkpoint_path_);
    } catch (const TransportError& e) {
      notice(std::string(e.what()) + " (the session goes on; a restart would resume from the previous checkpoint)");
    }
  }
  for (const auto& [ch, bytes] : outbox_) transport_.publish_raw(ch, bytes.data(), bytes.size());
  outbox_.clear();
  if (g.finished) {
    finished_ = true;
    return;
  }
  // Zero advances happen while a requested frame is on its way; many in a row: it never comes.
  zero_grants_ = g.until_utime <= c.utime ? zero_grants_ + 1 : 0;
  if (zero_grants_ > 1000) {
    error_ = "a requested camera frame never arrived (1000 clock rounds without progress)";
    finished_ = true;
    return;
  }
  ++grant_seq_;
  last_grant_until_ = g.until_utime;
  last_grant_stop_ = g.stop_on_event;
  publish_grant(g.until_utime, g.stop_on_event);
}

void Controller::on_status(const std::uint8_t* data, std::size_t size) {
  holdsite::arm_status_t s{};
  if (!decode(data, size, s)) return ignored(channel::kArmStatus, why_undecodable<holdsite::arm_status_t>(data, size, "arm_status_t"));
  cell_alive();
  if (have_status_ && s.sequence < status_seq_) return;  // an old state, late
  RobotState& r = status_;
  r.utime = s.utime;
  r.command_id = s.command_id;
  r.done = s.done;
  r.stop_reason = s.stop_reason;
  r.done_utime = s.done_utime;
  for (int i = 0; i < 3; ++i) r.position[static_cast<std::size_t>(i)] = s.position[i];
  r.wrist = s.wrist_rad;
  r.gap = s.gripper_gap;
  r.proximity = s.proximity;
  r.grasp = s.grasp;
  r.vacuum = s.vacuum;
  r.reason = s.reason;
  r.overload = s.overload;
  r.moving = s.moving;
  r.num_held = s.num_held;
  r.first_held = s.num_held > 0 && !s.held_part_ids.empty() ? s.held_part_ids[0] : -1;
  if (s.done && s.stop_reason == holdsite::arm_status_t::STOP_REJECTED && s.command_id != last_refusal_logged_) {
    last_refusal_logged_ = s.command_id;
    notice("the robot refused command " + std::to_string(s.command_id) + ": " + (s.reason.empty() ? "no reason given" : s.reason));
  }
  status_seq_ = s.sequence;
  have_status_ = true;
  // With the tool changer the cell says "both/<tool mounted>".
  const bool same_hand = config_.arm.both() ? s.hand.rfind(std::string(models::kBothHands) + "/", 0) == 0 : s.hand == config_.arm.hand;
  if (!same_hand && !hand_refused_) {
    // Commands for one hand drive another wrongly (a CLOSE that is suction, jaws that are not
    // there), as another camera's model would send the hand to the wrong places.
    hand_refused_ = true;
    const std::string what = "the cell's hand is \"" + s.hand + "\" but [arm] hand is \"" + config_.arm.hand +
                             "\"; start both with the same hand (holdsite-sim --hand, holdsite run --hand)";
    notice(what);
    cycle_.abort(executive_.now(), what);
  }
}

void Controller::on_heartbeat(const std::uint8_t* data, std::size_t size) {
  holdsite::heartbeat_t h{};
  if (!decode(data, size, h)) return ignored(channel::kHeartbeat, why_undecodable<holdsite::heartbeat_t>(data, size, "heartbeat_t"));
  if (h.process != "holdsite-sim") return;
  if (h.state == holdsite::heartbeat_t::FINISHED || h.state == holdsite::heartbeat_t::STOPPING || h.state == holdsite::heartbeat_t::FAILED)
    cell_finished_ = true;
  if (last_cell_wall_us_ >= 0) cell_alive();
}

void Controller::bad_frame(int bin, int kind, double calibration_z, const std::string& why) {
  ++bad_frames_;
  const int n = ++bad_in_row_[bin];
  std::string line = std::string("camera ") + bin_name(bin) + ": " + why + "; not analysed, no grasp on it";
  if (n > kMaxBadFrames) {
    notice(line);
    cycle_.abort(executive_.now(), std::string("camera ") + bin_name(bin) + ": " + std::to_string(n) +
                                       " bad frames in a row (last: " + why + ")");
    return;
  }
  const int id = request_image(bin, kind, calibration_z);
  cycle_.want_frame();  // asked again on the arm's behalf: it waits for this frame as for the first
  notice(line + "; requested a new frame (request " + std::to_string(id) + ", retry " + std::to_string(n) + " of " +
         std::to_string(kMaxBadFrames) + ")");
}

void Controller::on_image(const char* camera_channel, const std::uint8_t* data, std::size_t size) {
  holdsite::image_t im{};
  // The pixel count sits at byte 38 (after the fingerprint and the fixed fields): check it against
  // the datagram before the decoder allocates that many bytes.
  std::uint64_t hash = 0;
  for (std::size_t i = 0; i < 8 && i < size; ++i) hash = (hash << 8) | data[i];
  if (size >= 42 && hash == static_cast<std::uint64_t>(holdsite::image_t::getHash())) {
    const std::int64_t n = static_cast<std::int32_t>((std::uint32_t{data[38]} << 24) | (std::uint32_t{data[39]} << 16) |
                                                     (std::uint32_t{data[40]} << 8) | std::uint32_t{data[41]});
    if (n < 0 || n > static_cast<std::int64_t>(size) - 42)
      return ignored(camera_channel, std::to_string(size) + " bytes claiming " + std::to_string(n) + " bytes of pixels (truncated or damaged)");
  }
  if (!decode(data, size, im)) return ignored(camera_channel, why_undecodable<holdsite::image_t>(data, size, "image_t"));
  cell_alive();
  auto it = outstanding_.find(im.request_id);
  if (it == outstanding_.end()) {
    // A repeat of a frame we already have is normal on a lossy link; anything else is not ours.
    if (im.request_id <= 0 || im.request_id >= next_request_)
      ignored(camera_channel, "a frame for request " + std::to_string(im.request_id) + ", which this controller never made");
    return;
  }
  const Request q = it->second;
  outstanding_.erase(it);
  const std::string what = std::string(im.kind == holdsite::image_t::KIND_CALIBRATION ? "calibration frame" : "frame") + " " +
                           std::to_string(im.image_index) + " (request " + std::to_string(im.request_id) + ")";
  if (im.bin != q.bin || im.kind != q.kind)
    return bad_frame(q.bin, q.kind, q.calibration_z, what + " says bin " + std::to_string(im.bin) + " kind " + std::to_string(im.kind) + ", not what was asked");
  if (camera_refused_) return;
  if (im.format != holdsite::image_t::FORMAT_GRAY8 && im.format != holdsite::image_t::FORMAT_DEPTH16 &&
      im.format != holdsite::image_t::FORMAT_IR8)
    return bad_frame(q.bin, q.kind, q.calibration_z, what + " has format " + std::to_string(im.format) + ", none that image_t defines");
  // The cell's camera kind shows in every frame: a depth camera sends its depth (bin frames) and
  // its infrared image (calibration frames), an intensity camera gray. Frames of the other kind
  // would be read wrongly by everything after, so the session stops, as for another camera's
  // calibration file.
  const bool cell_depth = im.format != holdsite::image_t::FORMAT_GRAY8;
  const bool calib_frame = im.kind == holdsite::image_t::KIND_CALIBRATION;
  const bool depth = config_.camera_kind == CameraKind::Depth;
  std::string refusal;
  if (cell_depth != depth || (depth && calib_frame != (im.format == holdsite::image_t::FORMAT_IR8)))
    refusal = std::string("the cell's camera ") + bin_name(q.bin) + " is " + (cell_depth ? "a depth camera" : "an intensity camera") +
              " (its " + what + " is " +
              (im.format == holdsite::image_t::FORMAT_DEPTH16 ? "16-bit depth" : im.format == holdsite::image_t::FORMAT_IR8 ? "a depth camera's infrared image" : "8-bit gray") +
              ") but this controller has [camera] kind = \"" + to_string(config_.camera_kind) +
              "\"; give both the same kind ([camera] kind; holdsite-sim --camera; holdsite run --camera)";
  else if (im.format == holdsite::image_t::FORMAT_DEPTH16 &&
           !(std::abs(im.depth_mm_per_count - config_.detector.depth_mm_per_count) <= 1e-9 * config_.detector.depth_mm_per_count))
    refusal = std::string("the cell's depth camera ") + bin_name(q.bin) + " counts " + std::to_string(im.depth_mm_per_count) +
              " mm per count but this controller has [detector] depth_mm_per_count = " +
              std::to_string(config_.detector.depth_mm_per_count) + " (T and the magnitudes would be in the wrong unit); set it to the camera's";
  if (!refusal.empty()) {
    camera_refused_ = true;
    notice(refusal);
    cycle_.abort(executive_.now(), refusal);
    return;
  }
  const std::int64_t bytes_per_pixel = im.format == holdsite::image_t::FORMAT_DEPTH16 ? 2 : 1;
  if (im.size != static_cast<std::int32_t>(im.data.size()) || static_cast<std::int64_t>(im.width) * im.height * bytes_per_pixel != im.size)
    return bad_frame(q.bin, q.kind, q.calibration_z,
                     what + ": " + std::to_string(im.width) + " x " + std::to_string(im.height) + " pixels" +
                         (bytes_per_pixel == 2 ? " of 2 bytes" : "") + " but size " + std::to_string(im.size) + " and " +
                         std::to_string(im.data.size()) + " bytes of data");
  const Gray8View view(im.data.data(), im.width, im.height);
  if (const char* e = frame_error(view, config_.image_width, config_.image_height))
    return bad_frame(q.bin, q.kind, q.calibration_z,
                     what + " is " + std::to_string(im.width) + " x " + std::to_string(im.height) + ", expected " +
                         std::to_string(config_.image_width) + " x " + std::to_string(config_.image_height) + " (" + e + ")");
  if (bytes_per_pixel == 2) {
    // Little-endian counts (image_t) into height counts, the dropouts filled (depth.hpp).
    const std::size_t n = static_cast<std::size_t>(im.width) * static_cast<std::size_t>(im.height);
    heights_.resize(n);
    for (std::size_t i = 0; i < n; ++i)
      heights_[i] = static_cast<std::uint16_t>(im.data[2 * i] | (static_cast<unsigned>(im.data[2 * i + 1]) << 8));
    const long missing = depth_to_height(heights_.data(), im.width, im.height, heights_.data());
    // A real depth frame of a bin has a few % dropouts; most of it without data is a camera that
    // sees nothing (covered, blinded): its peaks would be the fill's.
    if (2 * missing > static_cast<long>(n))
      return bad_frame(q.bin, q.kind, q.calibration_z,
                       what + ": no depth data in " + std::to_string(missing) + " of " + std::to_string(n) + " pixels");
  } else if (const char* e = frame_content_error(view)) {
    return bad_frame(q.bin, q.kind, q.calibration_z, what + ": " + e);
  }
  bad_in_row_[q.bin] = 0;
  if (im.kind == holdsite::image_t::KIND_CALIBRATION) {
    cycle_.on_calibration_image(im.bin, im.calibration_z, im.data.data(), im.width, im.height, im.utime);
    trace_.add(im.utime, TaskId::Executive, EventKind::ImageArrived, im.bin, -1);
    return;
  }
  const bool ok = bytes_per_pixel == 2 ? vision_.submit(im.bin, im.image_index, im.utime, heights_.data(), im.width, im.height)
                                       : vision_.submit(im.bin, im.image_index, im.utime, im.data.data(), im.width, im.height);
  if (!ok) {
    error_ = vision_.error();
    return;
  }
  if (external_) external_->expect(im.bin, im.request_id, im.image_index, steady_us());
  cycle_.on_bin_image(im.bin, im.utime);
  trace_.add(im.utime, TaskId::Executive, EventKind::ImageArrived, im.bin, im.image_index);
}

void Controller::publish_results(std::int64_t now, bool force_stats) {
  for (int b = 0; b < 2; ++b) {
    const auto& r = vision_.result(b);
    if (r.done_utime == 0 || r.done_utime == published_done_[b] || r.slices == 0) continue;
    published_done_[b] = r.done_utime;
    holdsite::holdsite_list_t l{};
    l.utime = r.done_utime;
    l.image_utime = r.image_utime;
    l.bin = static_cast<std::int8_t>(b);
    l.image_index = r.image_index;
    l.empty = r.empty;
    l.ops = static_cast<std::int64_t>(r.ops);
    l.slices = r.slices;
    l.analysis_seconds = utime_to_seconds(r.cost_utime);
    l.inhibited_sites = r.inhibited;
    l.num_holdsites = static_cast<std::int16_t>(r.count);
    const CameraModel& cam = cycle_.camera(b);
    for (int i = 0; i < r.count; ++i) {
      const Holdsite& h = r.holdsites[i];
      holdsite::holdsite_t t{};
      t.rank = static_cast<std::int16_t>(h.rank);
      t.x_px = h.cx;
      t.y_px = h.cy;
      t.angle_rad = deg_to_rad(h.angle_deg);
      t.magnitude = h.magnitude;
      t.ambiguous = h.ambiguous;
      if (cam.valid()) {
        t.wrist_rad = cycle_.wrist_for(b, h);
        auto los = cam.line_of_sight(h.cx, h.cy);
        for (int k = 0; k < 3; ++k) t.los_point[k] = los.point[static_cast<std::size_t>(k)], t.los_direction[k] = los.direction[static_cast<std::size_t>(k)];
      }
      l.holdsites.push_back(t);
    }
    // Which filters re-ranked them, so that a replay can design the same ones.
    if (r.rescored) {
      for (const auto& f : vision_.rescorer_info(b)) l.filter_parts.push_back(f.part), l.filter_m_per_px.push_back(f.m_per_px);
      l.num_filters = static_cast<std::int8_t>(l.filter_parts.size());
    }
    transport_.publish(channel::kVision[b], l);
  }
  const CycleStats& s = cycle_.stats();
  const bool over = s.finished || !s.failure.empty();
  if (force_stats || s.image_cycles != published_cycles_ || (over && !final_stats_published_)) {
    published_cycles_ = s.image_cycles;
    final_stats_published_ = over;
    holdsite::cycle_stats_t m{};
    m.utime = now;
    m.images = s.images;
    m.image_cycles = s.image_cycles;
    m.attempts = s.attempts;
    for (int k = 0; k < 3; ++k) m.removed_at[k] = s.removed_at[k];
    m.not_removed = s.not_removed;
    const double n = std::max(1, s.image_cycles);
    m.p1 = s.removed_at[0] / n;
    m.p2 = s.removed_at[1] / n;
    m.p3 = s.removed_at[2] / n;
    m.parts_removed = s.parts_removed;
    m.double_picks = s.double_picks;
    m.unreachable = s.unreachable;
    m.vision_overruns = s.overruns;
    m.arm_seconds = utime_to_seconds(s.arm_utime);
    m.vision_seconds = vision_seconds();
    const double t = s.start_utime >= 0 ? utime_to_seconds((s.finished ? s.end_utime : now) - s.start_utime) : 0.0;
    m.session_seconds = t;
    m.seconds_per_piece = s.parts_removed ? t / s.parts_removed : 0.0;
    m.bin_empty[0] = s.bin_empty[0];
    m.bin_empty[1] = s.bin_empty[1];
    m.finished = s.finished || !s.failure.empty();
    m.failure = s.failure;
    m.ignored_messages = ignored_;
    m.bad_frames = bad_frames_;
    m.retransmits = retransmits_;
    m.cell_outages = outages_;
    m.cell_lost = cell_lost_;
    transport_.publish(channel::kStats, m);
  }
}

void Controller::on_ext_vision(int bin, const std::uint8_t* data, std::size_t size) {
  if (!external_ || finished_) return;
  const ExternalVision::Reply r = external_->on_reply(bin, data, size, steady_us(), next_request_ - 1);
  const std::string who = "external vision" + (external_->node_name().empty() ? std::string() : " node " + external_->node_name());
  switch (r) {
    case ExternalVision::Reply::Repeat:
      return;  // normal on a lossy link, as a repeated frame is
    case ExternalVision::Reply::Invalid:
      return ignored(channel::kExtVision[bin], external_->why());
    case ExternalVision::Reply::Stale:
      // A late answer: its frame is skipped now (poll_external), not after another wait.
      ignored(channel::kExtVision[bin], external_->why());
      return poll_external();
    case ExternalVision::Reply::Failed:
      skip_external(bin, who + ": " + external_->why());
      return release_held_tick();
    case ExternalVision::Reply::Accepted:
      ext_skips_in_row_[bin] = 0;
      if (!external_->why().empty()) notice(who + ": " + external_->why());
      return release_held_tick();
  }
}

void Controller::poll_external() {
  if (!external_ || finished_) return;
  const std::int64_t now = steady_us();
  for (const int b : external_->expire(now)) {
    char buf[200];
    std::snprintf(buf, sizeof buf, "no usable answer to frame %d (request %d) within %.3g s ([vision] external_budget_seconds)",
                  external_->awaited_index(b), external_->awaited_request(b), config_.external.budget_seconds);
    const std::string who = "external vision" + (external_->node_name().empty() ? std::string() : " node " + external_->node_name());
    skip_external(b, who + ": " + buf);
  }
  release_held_tick();
}

void Controller::skip_external(int bin, const std::string& why) {
  // Counted with the bad frames (HOLDSITE_STATS), but in a row of its own: the frames themselves
  // were good, so the bad-frame row starts again with each of them.
  ++bad_frames_;
  const int n = ++ext_skips_in_row_[bin];
  const std::string line = std::string("camera ") + bin_name(bin) + ": " + why + "; frame skipped, no grasp on it";
  if (n > kMaxBadFrames) {
    notice(line);
    cycle_.abort(executive_.now(), std::string("external vision: ") + std::to_string(n) + " frames of bin " + bin_name(bin) +
                                       " in a row without a usable answer (last: " + why + ")");
    return;
  }
  const int id = request_image(bin, holdsite::image_t::KIND_BIN, 0.0);
  cycle_.want_frame();  // asked again on the arm's behalf: it waits for this frame as for the first
  notice(line + "; requested a new frame (request " + std::to_string(id) + ", skip " + std::to_string(n) + " of " +
         std::to_string(kMaxBadFrames) + ")");
}

void Controller::release_held_tick() {
  if (held_tick_.empty() || awaiting_external()) return;
  std::vector<std::uint8_t> tick;
  tick.swap(held_tick_);
  on_clock(tick.data(), tick.size());
}

}  // namespace holdsite
