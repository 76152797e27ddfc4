#include "holdsite/cell_server.hpp"

#include <cmath>

#include <holdsite/arm_command_t.hpp>
#include <holdsite/arm_status_t.hpp>
#include <holdsite/camera_request_t.hpp>
#include <holdsite/cell_truth_t.hpp>
#include <holdsite/clock_t.hpp>
#include <holdsite/cycle_stats_t.hpp>
#include <holdsite/image_t.hpp>

namespace holdsite {

namespace {
using Cmd = holdsite::arm_command_t;
using St = holdsite::arm_status_t;

std::int8_t stop_reason(const std::string& r, bool gripper) {
  if (gripper) return r == "blocked" ? St::STOP_BLOCKED : St::STOP_REACHED;  // opened, holding, closed_empty, stopped
  if (r == "reached" || r == "stopped") return St::STOP_REACHED;
  if (r == "proximity") return St::STOP_PROXIMITY;
  if (r == "depth_limit") return St::STOP_LIMIT;
  if (r == "overload") return St::STOP_OVERLOAD;
  if (r == "blocked") return St::STOP_BLOCKED;
  return St::STOP_NONE;
}
}  // namespace

CellServer::CellServer(sim::Cell& cell, Transport& transport) : cell_(cell), transport_(transport) {
  transport_.subscribe_raw(channel::kArmCommand, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_command(d, n); });
  transport_.subscribe_raw(channel::kCameraRequest, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_request(d, n); });
  transport_.subscribe_raw(channel::kClock, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_clock(d, n); });
  transport_.subscribe_raw(channel::kStats, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_stats(d, n); });
}

std::int64_t CellServer::utime() const { return static_cast<std::int64_t>(std::llround(cell_.time() * 1e6)); }

void CellServer::start() {
  last_seq_ = 0;
  publish_state(0);
}

void CellServer::repeat_tick() {
  if (last_seq_ >= 0) publish_state(last_seq_);
}

void CellServer::on_command(const std::uint8_t* d, std::size_t n) {
  holdsite::arm_command_t c{};
  if (!decode(d, n, c) || c.command_id <= command_id_) return;  // repeats are ignored
  command_id_ = c.command_id;
  done_utime_ = -1;
  rejected_ = false;
  sim::CommandReply r;
  switch (c.kind) {
    case Cmd::MOVE: r = cell_.move_to(c.position[0], c.position[1], c.position[2], c.wrist_rad), on_gripper_ = false; break;
    case Cmd::GUARDED_MOVE:
      r = cell_.guarded_move({c.direction[0], c.direction[1], c.direction[2]}, c.max_distance, c.max_speed), on_gripper_ = false;
      break;
    case Cmd::OPEN: r = cell_.open(c.gripper_width), on_gripper_ = true; break;
    case Cmd::CLOSE: r = cell_.close(c.gripper_force), on_gripper_ = true; break;
    case Cmd::STOP: r = cell_.stop(), on_gripper_ = false; break;
    default: r.accepted = false, r.reason = "unknown command kind " + std::to_string(c.kind);
  }
  sim_id_ = r.id;
  if (!r.accepted) {
    rejected_ = true;
    refusal_ = r.reason;
    done_utime_ = utime();
  }
}

void CellServer::on_request(const std::uint8_t* d, std::size_t n) {
  holdsite::camera_request_t q{};
  if (!decode(d, n, q) || (q.bin != 0 && q.bin != 1)) return;
  const bool calib = q.kind == holdsite::image_t::KIND_CALIBRATION;
  if (calib) cell_.place_calibration_target(q.bin, q.calibration_z - cell_.bin_floor_centre(q.bin)[2]);
  sim::Frame f = cell_.render(q.bin);
  if (calib) cell_.place_calibration_target(q.bin, -1.0);
  holdsite::image_t im{};
  im.utime = utime();
  im.request_id = q.request_id;
  im.bin = q.bin;
  im.kind = q.kind;
  im.image_index = frames_[q.bin][calib ? 1 : 0]++;
  im.calibration_z = calib ? q.calibration_z : 0.0;
  im.width = static_cast<std::int16_t>(f.size);
  im.height = static_cast<std::int16_t>(f.size);
  im.size = static_cast<std::int32_t>(f.gray.size());
  im.data = std::move(f.gray);
  transport_.publish(channel::kCamera[q.bin], im);
}

bool CellServer::current_done(const sim::RobotStatus& s) const {
  if (command_id_ == 0) return false;
  if (rejected_) return true;
  const sim::ChannelStatus& ch = on_gripper_ ? s.gripper : s.arm;
  return ch.id == sim_id_ && (ch.state == sim::CommandState::Done || ch.state == sim::CommandState::Failed);
}

void CellServer::on_clock(const std::uint8_t* d, std::size_t n) {
  holdsite::clock_t c{};
  if (!decode(d, n, c) || c.kind != holdsite::clock_t::GRANT) return;
  if (c.sequence <= last_seq_) {
    if (c.sequence == last_seq_) publish_state(last_seq_);  // the controller missed our TICK
    return;
  }
  ++grants_;
  // Whole steps until the clock reaches until_utime; or the first step that finishes the command.
  const bool was_done = current_done(cell_.status());
  while (utime() < c.until_utime) {
    cell_.step();
    ++steps_;
    if (done_utime_ < 0 && !was_done && current_done(cell_.status())) {
      done_utime_ = utime();
      if (c.stop_on_event) break;
    }
  }
  last_seq_ = c.sequence;
  publish_state(c.sequence);
}

void CellServer::on_stats(const std::uint8_t* d, std::size_t n) {
  holdsite::cycle_stats_t s{};
  if (decode(d, n, s) && s.finished) done_ = true;
}

void CellServer::publish_state(std::int64_t sequence) {
  const sim::RobotStatus s = cell_.status();
  holdsite::arm_status_t a{};
  a.utime = utime();
  a.command_id = command_id_;
  a.done = current_done(s);
  if (a.done && done_utime_ < 0) done_utime_ = a.utime;
  a.done_utime = a.done ? done_utime_ : 0;
  a.stop_reason = !a.done ? St::STOP_NONE : rejected_ ? St::STOP_REJECTED : stop_reason((on_gripper_ ? s.gripper : s.arm).reason, on_gripper_);
  a.position[0] = s.x, a.position[1] = s.y, a.position[2] = s.z;
  a.wrist_rad = s.wrist;
  a.gripper_gap = s.gap;
  a.proximity = s.proximity;
  a.grasp = s.grasp;
  a.overload = s.overload;
  a.moving = s.moving;
  const std::vector<int> held = cell_.parts_in_hand();
  a.num_held = static_cast<std::int16_t>(held.size());
  a.held_part_ids.assign(held.begin(), held.end());
  max_held_ = std::max(max_held_, static_cast<int>(held.size()));
  transport_.publish(channel::kArmStatus, a);

  const std::array<int, 6> census = cell_.census();
  holdsite::cell_truth_t t{};
  t.utime = a.utime;
  t.in_bin[0] = census[static_cast<std::size_t>(sim::Location::BinA)];
  t.in_bin[1] = census[static_cast<std::size_t>(sim::Location::BinB)];
  t.in_hand = census[static_cast<std::size_t>(sim::Location::Hand)];
  t.delivered = census[static_cast<std::size_t>(sim::Location::Site1)] + census[static_cast<std::size_t>(sim::Location::Site2)];
  t.fallen = census[static_cast<std::size_t>(sim::Location::Out)];
  t.parts_total = t.in_bin[0] + t.in_bin[1] + t.in_hand + t.delivered + t.fallen;
  transport_.publish(channel::kTruth, t);

  holdsite::clock_t c{};
  c.utime = a.utime;
  c.kind = holdsite::clock_t::TICK;
  c.sequence = sequence;
  c.step_utime = static_cast<std::int64_t>(std::llround(cell_.config().physics.dt * 1e6));
  transport_.publish(channel::kClock, c);
}

}  // namespace holdsite
