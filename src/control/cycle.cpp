#include "holdsite/control/cycle.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <holdsite/arm_command_t.hpp>
#include <holdsite/arm_status_t.hpp>
#include <holdsite/grasp_result_t.hpp>
#include <holdsite/image_t.hpp>

#include "holdsite/control/designed.hpp"
#include "holdsite/error.hpp"
#include "holdsite/units.hpp"

namespace holdsite {

namespace {
using Cmd = holdsite::arm_command_t;
using St = holdsite::arm_status_t;
using GR = holdsite::grasp_result_t;
}  // namespace

Cycle::Cycle(const ControllerConfig& config, VisionTask& vision, RobotPort& port, Trace& trace)
    : config_(config), vision_(vision), port_(port), trace_(trace) {
  // `config` is validated by its owner (Controller), once.
  for (auto& b : calib_)
    for (auto& p : b) p.resize(static_cast<std::size_t>(config.image_width) * config.image_height);
}

std::string Cycle::set_camera(int bin, const CameraModel& m) {
  camera_[bin] = m;
  return install_designed_filters(config_, camera_[bin], bin, vision_);
}

bool Cycle::ready(std::int64_t now, std::int64_t* since) const {
  // Ready since the later of: the event it waits for, and the moment it began to wait.
  std::int64_t t = 0;
  const bool r = ready_impl(now, &t);
  *since = std::max(t, wait_since_);
  return r;
}

bool Cycle::ready_impl(std::int64_t now, std::int64_t* since) const {
  switch (wait_) {
    case Wait::Robot:
      if (state_ == State::Start) {
        *since = now;
        return true;
      }
      if (robot_.command_id == pending_command_ && robot_.done) {
        *since = robot_.done_utime;
        return true;
      }
      if (now >= deadline_) {  // timed out: run() stops the robot
        *since = deadline_;
        return true;
      }
      return false;
    case Wait::Vision: {
      const auto& r = vision_.result(bin_);
      if (!awaiting_image_[bin_] && r.ready && r.image_index > consumed_index_[bin_]) {
        *since = r.done_utime;
        return true;
      }
      return false;
    }
    case Wait::Image:
      if (calib_have_[0][0] && calib_have_[0][1] && calib_have_[1][0] && calib_have_[1][1]) {
        *since = calib_utime_;
        return true;
      }
      return false;
    case Wait::None: *since = now; return true;
    case Wait::Finished: return false;
  }
  return false;
}

void Cycle::on_calibration_image(int bin, double z, const std::uint8_t* data, int width, int height, std::int64_t utime) {
  if (bin < 0 || bin > 1 || width != config_.image_width || height != config_.image_height) return;
  const int plane = std::abs(z - config_.calibration.z_low) < std::abs(z - config_.calibration.z_high) ? 0 : 1;
  std::copy(data, data + calib_[bin][plane].size(), calib_[bin][plane].begin());
  calib_have_[bin][plane] = true;
  calib_utime_ = std::max(calib_utime_, utime);
}

void Cycle::command(std::int64_t now, int kind, const std::array<double, 3>& p, double wrist,
                    const std::array<double, 3>& dir, double max_distance, double speed, double width, double force) {
  pending_command_ = port_.send_command(kind, p, wrist, dir, max_distance, speed, width, force);
  pending_kind_ = kind;
  // Timeouts: generous bounds of what each motion can take on the robot's limits.
  double seconds = 3.0;
  if (kind == Cmd::OPEN || kind == Cmd::CLOSE) seconds = config_.arm.gripper_timeout;
  if (kind == Cmd::MOVE) {
    const double d = std::sqrt(std::pow(p[0] - robot_.position[0], 2) + std::pow(p[1] - robot_.position[1], 2) +
                               std::pow(p[2] - robot_.position[2], 2));
    seconds += d / 0.1;
  } else if (kind == Cmd::GUARDED_MOVE) {
    seconds += max_distance / std::max(speed, 1e-3);
  }
  deadline_ = now + static_cast<std::int64_t>(seconds * 1e6);
  command_utime_ = now;
  wait_since_ = now;
  wait_ = Wait::Robot;
  trace_.add(now, TaskId::Arm, EventKind::ArmCommand, bin_, kind);
}

void Cycle::open_jaws(std::int64_t now) {
  command(now, Cmd::OPEN, robot_.position, 0, {0, 0, -1}, 0, 0, config_.arm.open_width);
}

double Cycle::wrist_for(int bin, const Holdsite& h) const {
  const double a = deg_to_rad(h.angle_deg);
  return camera_[bin].wrist_angle(h.cx, h.cy, a, config_.cell.floor_z + config_.arm.wrist_plane_dz);
}

std::array<double, 4> Cycle::view_box(int bin) const {
  std::array<double, 4> b{1e300, 1e300, -1e300, -1e300};
  const double w = config_.image_width - 1, h = config_.image_height - 1;
  for (double z : {config_.cell.floor_z, config_.arm.approach_z})
    for (auto [u, v] : {std::pair{0.0, 0.0}, {w, 0.0}, {0.0, h}, {w, h}}) {
      auto p = camera_[bin].point_at_z(u, v, z);
      b[0] = std::min(b[0], p[0]), b[1] = std::min(b[1], p[1]), b[2] = std::max(b[2], p[0]), b[3] = std::max(b[3], p[1]);
    }
  return b;
}

bool Cycle::clear_of_view(int bin, const std::array<double, 3>& p) const {
  if (!camera_[bin].valid()) return false;
  auto b = view_box(bin);
  const double m = config_.cell.clear_margin;
  return p[0] < b[0] - m || p[0] > b[2] + m || p[1] < b[1] - m || p[1] > b[3] + m;
}

void Cycle::image_bin(std::int64_t now, int bin) {
  const int id = port_.request_image(bin, holdsite::image_t::KIND_BIN, 0.0);
  want_frame();
  awaiting_image_[bin] = true;
  trace_.add(now, TaskId::Arm, EventKind::ImageRequest, bin, id);
}

bool Cycle::held() const {
  // The grasp sensor; optionally also the finger encoders (jaws stopped apart).
  return robot_.grasp || (config_.arm.held_min_gap > 0 && robot_.gap >= config_.arm.held_min_gap);
}

void Cycle::finish(std::int64_t now, const std::string& failure) {
  stats_.finished = failure.empty();
  stats_.failure = failure;
  stats_.end_utime = now;
  state_ = State::Finished;
  wait_ = Wait::Finished;
  trace_.add(now, TaskId::Arm, EventKind::Finished, -1, failure.empty() ? 0 : 1);
}

void Cycle::go_to_bin(std::int64_t now, int bin) {
  if (stats_.bin_empty[0] && stats_.bin_empty[1]) return finish(now);
  if (stats_.bin_empty[bin]) bin = 1 - bin;
  bin_ = bin;
  vision_.needed_next(bin);
  state_ = State::WaitVision;
  wait_ = Wait::Vision;
  wait_since_ = now;
  std::int64_t since;
  // The budget: this bin's analysis had the arm's whole work on the other bin to finish.
  if (!startup_ && !stats_.bin_empty[1 - bin] && !ready(now, &since)) {
    ++stats_.overruns;
    trace_.add(now, TaskId::Arm, EventKind::Overrun, bin, consumed_index_[bin] + 1);
  }
}

bool Cycle::inside_bin(int bin, const Holdsite& h) const {
  // On the line of sight at the wrist plane (nearly vertical: the height hardly matters).
  const auto p = camera_[bin].point_at_z(h.cx, h.cy, config_.cell.floor_z + config_.arm.wrist_plane_dz);
  const double half = config_.cell.bin_size / 2 + config_.cell.site_margin;
  return std::abs(p[0] - config_.cell.bin_center[bin][0]) <= half && std::abs(p[1] - config_.cell.bin_center[bin][1]) <= half;
}

bool Cycle::next_site() {
  // Holdsites outside the bin (a part leaning over the rim, one fallen beside the bin) are not
  // tried: a grasp there jams the hand against the wall. Each is remembered as a failure, so
  // the failure memory retires it and the bin can still be found empty.
  while (next_site_ < result_.count) {
    const Holdsite& h = result_.holdsites[next_site_++];
    if (inside_bin(bin_, h)) {
      site_ = h;
      return true;
    }
    vision_.report_failure(bin_, static_cast<int>(std::lround(h.cx)), static_cast<int>(std::lround(h.cy)));
    ++stats_.outside_bin;
  }
  return false;
}

void Cycle::begin_attempt(std::int64_t now) {
  ++stats_.attempts;
  attempt_start_ = now;
  pending_outcome_ = -1;
  held_at_lift_ = 0;
  first_held_ = -1;
  trace_.add(now, TaskId::Arm, EventKind::Attempt, bin_, attempt_);
  auto p = camera_[bin_].point_at_z(site_.cx, site_.cy, config_.arm.approach_z);
  state_ = State::Approach;
  command(now, Cmd::MOVE, p, wrist_for(bin_, site_));
}

void Cycle::attempt_failed(std::int64_t now, int outcome) {
  // Where the grasp was aimed (the refined centre): replay reads the same from the logged result.
  vision_.report_failure(bin_, static_cast<int>(std::lround(site_.cx)), static_cast<int>(std::lround(site_.cy)));
  // A hand that no motion can move (wedged, every command refused) must end the session, not
  // loop: count failures that leave it where the last one did.
  const auto& p = robot_.position;
  const double moved = std::sqrt(std::pow(p[0] - last_fail_position_[0], 2) + std::pow(p[1] - last_fail_position_[1], 2) +
                                 std::pow(p[2] - last_fail_position_[2], 2));
  stuck_ = (outcome == GR::REJECTED || outcome == GR::OVERLOAD) && moved < 0.001 ? stuck_ + 1 : 0;
  last_fail_position_ = p;
  port_.grasp_result(bin_, image_index_, attempt_, outcome, site_, stop_position_, held_at_lift_, first_held_,
                     now - attempt_start_);
  trace_.add(now, TaskId::Arm, EventKind::GraspResult, bin_, outcome);
  if (stuck_ >= 6) {
    char buf[160];
    std::snprintf(buf, sizeof buf, "the robot is stuck at (%.3f, %.3f, %.3f) m: six attempts in a row failed without moving it", p[0], p[1], p[2]);
    return finish(now, buf);
  }
  if (attempt_ < config_.max_attempts && next_site()) {
    ++attempt_;
    return begin_attempt(now);
  }
  ++stats_.not_removed;
  ++stats_.image_cycles;
  state_ = State::Retreat;
  command(now, Cmd::MOVE, config_.cell.home, 0.0);
}

bool Cycle::command_ended(std::int64_t now) {
  const bool done = robot_.command_id == pending_command_ && robot_.done;
  if (stats_.start_utime >= 0)  // the session proper: calibration is not part of the cycle
    stats_.arm_utime += std::max<std::int64_t>(0, (done ? robot_.done_utime : now) - command_utime_);
  if (!done) {
    // The command did not finish in time. A gripper motion counts as finished where it is;
    // an arm motion is stopped, and then counts as blocked.
    ++stats_.timeouts;
    trace_.add(now, TaskId::Arm, EventKind::ArmDone, bin_, -1);
    if (pending_kind_ == Cmd::OPEN || pending_kind_ == Cmd::CLOSE) {
      robot_.stop_reason = St::STOP_REACHED;
    } else if (!stopping_) {
      stopping_ = true;
      const int kind = pending_kind_;
      command(now, Cmd::STOP, robot_.position);
      pending_kind_ = kind;
      return false;
    } else {
      finish(now, "the robot did not stop after a timed-out motion");
      return false;
    }
  }
  if (stopping_) {
    stopping_ = false;
    robot_.stop_reason = St::STOP_BLOCKED;
  }
  return true;
}

void Cycle::run(std::int64_t now) {
  if (wait_ == Wait::Robot && state_ != State::Start && !command_ended(now)) return;
  if (stats_.start_utime >= 0 && now - stats_.start_utime > config_.max_session_utime)
    return finish(now, "the session exceeded session.max_sim_seconds of simulated time");
  switch (state_) {
    case State::Start:
      state_ = State::Calibrating;
      return command(now, Cmd::MOVE, config_.cell.home, 0.0);
    case State::Calibrating: return request_calibration(now);
    case State::StartImages: return calibrate(now);
    case State::WaitVision: return take_holdsites(now);
    case State::Approach:
    case State::Open: return approach(now);
    case State::Guarded:
    case State::Deepen: return descent(now);
    case State::Close: return close(now);
    case State::Lift: return lift(now);
    case State::Recover:
    case State::Unhook:
    case State::UnhookLift: return recover(now);
    case State::Transit:
    case State::ToReceive: return carry(now);
    case State::Release:
    case State::ReleaseDropped: return release(now);
    case State::Retreat:
      image_bin(now, bin_);
      return go_to_bin(now, 1 - bin_);
    case State::Finished: return;
  }
}

void Cycle::request_calibration(std::int64_t now) {
  if (robot_.stop_reason != St::STOP_REACHED) return finish(now, "the robot could not reach HOME");
  for (int b = 0; b < 2; ++b)
    for (double z : {config_.calibration.z_low, config_.calibration.z_high}) {
      const int id = port_.request_image(b, holdsite::image_t::KIND_CALIBRATION, z);
      want_frame();
      trace_.add(now, TaskId::Arm, EventKind::ImageRequest, b, id);
    }
  state_ = State::StartImages;
  wait_ = Wait::Image;
  wait_since_ = now;
}

void Cycle::calibrate(std::int64_t now) {
  const auto& cell = config_.cell;
  for (int b = 0; b < 2; ++b) {
    CalibrationTarget t = config_.calibration.target;
    t.center_x = cell.bin_center[b][0];
    t.center_y = cell.bin_center[b][1];
    const int w = config_.image_width, h = config_.image_height;
    try {
      camera_[b] = CameraModel::calibrate(Gray8View(calib_[b][0].data(), w, h), config_.calibration.z_low,
                                          Gray8View(calib_[b][1].data(), w, h), config_.calibration.z_high, t);
    } catch (const CalibrationError& e) {
      return finish(now, std::string("camera ") + (b ? "B" : "A") + ": " + e.what());
    }
    if (const std::string e = install_designed_filters(config_, camera_[b], b, vision_); !e.empty()) return finish(now, e);
    ++stats_.calibrations;
    trace_.add(now, TaskId::Arm, EventKind::Calibrated, b,
               static_cast<std::int64_t>(std::lround(1e6 * std::max(camera_[b].rms_residual(0), camera_[b].rms_residual(1)))));
  }
  for (int b = 0; b < 2; ++b) {
    if (!clear_of_view(b, cell.home)) return finish(now, std::string("cell.home is inside camera ") + (b ? "B" : "A") + "'s view");
    if (!clear_of_view(b, cell.receive[b]))
      return finish(now, std::string("cell.receive of bin ") + (b ? "B" : "A") + " is inside that camera's view");
  }
  stats_.start_utime = now;
  image_bin(now, 0);
  image_bin(now, 1);
  go_to_bin(now, 0);
}

void Cycle::take_holdsites(std::int64_t now) {
  result_ = vision_.result(bin_);
  consumed_index_[bin_] = result_.image_index;
  image_index_ = result_.image_index;
  startup_ = false;
  ++stats_.images;
  if (result_.empty) {
    stats_.bin_empty[bin_] = true;
    trace_.add(now, TaskId::Arm, EventKind::BinEmpty, bin_, image_index_);
    return go_to_bin(now, 1 - bin_);
  }
  vision_.needed_next(1 - bin_);
  attempt_ = 1;
  next_site_ = 0;
  if (!next_site()) {
    // Every holdsite lay outside the bin: no attempt, so no image cycle; a new image. The
    // memory retires what it can, but a pile leaning over the rim can offer more sites than
    // it holds: after kOutsideOnly such images in a row what is left is out of reach, and
    // the bin counts as empty (parts_left says how many stayed).
    if (++outside_only_[bin_] >= kOutsideOnly) {
      stats_.bin_empty[bin_] = true;
      trace_.add(now, TaskId::Arm, EventKind::BinEmpty, bin_, image_index_);
      return go_to_bin(now, 1 - bin_);
    }
    state_ = State::Retreat;
    return command(now, Cmd::MOVE, config_.cell.home, 0.0);
  }
  outside_only_[bin_] = 0;
  begin_attempt(now);
}

void Cycle::lift_to_approach(std::int64_t now) {
  command(now, Cmd::MOVE, {robot_.position[0], robot_.position[1], config_.arm.approach_z}, robot_.wrist);
}

void Cycle::approach(std::int64_t now) {
  const auto& arm = config_.arm;
  if (state_ == State::Approach) {
    if (robot_.stop_reason != St::STOP_REACHED) {
      stop_position_ = robot_.position;
      return attempt_failed(now, GR::REJECTED);
    }
    if (robot_.gap < arm.open_width - 0.002) {
      state_ = State::Open;
      return open_jaws(now);
    }
  } else if (robot_.stop_reason != St::STOP_REACHED) {  // the OPEN over the holdsite
    return attempt_failed(now, GR::REJECTED);
  }
  // Over the holdsite, jaws open: down its line of sight until the proximity sensor trips.
  auto los = camera_[bin_].line_of_sight(site_.cx, site_.cy);
  const double floor = config_.cell.floor_z + arm.floor_clearance;
  const double dist = std::max(0.0, (robot_.position[2] - floor) / -los.direction[2]);
  state_ = State::Guarded;
  command(now, Cmd::GUARDED_MOVE, robot_.position, 0, los.direction, dist, arm.guarded_speed);
}

void Cycle::descent(std::int64_t now) {
  const auto& arm = config_.arm;
  if (state_ == State::Deepen) {
    // Whatever stopped it (the travel, or touching something), close where the hand is.
    state_ = State::Close;
    return command(now, Cmd::CLOSE, robot_.position, 0, {0, 0, -1}, 0, 0, 0, arm.grip_force);
  }
  stop_position_ = robot_.position;
  if (robot_.stop_reason == St::STOP_PROXIMITY) {
    if (arm.grasp_depth > 0) {
      // Deeper than the proximity sensor stops: more of the pads on the part.
      auto los = camera_[bin_].line_of_sight(site_.cx, site_.cy);
      state_ = State::Deepen;
      const auto& p = robot_.position;
      const auto& d = los.direction;
      return command(now, Cmd::MOVE, {p[0] + d[0] * arm.grasp_depth, p[1] + d[1] * arm.grasp_depth, p[2] + d[2] * arm.grasp_depth},
                     robot_.wrist);
    }
    state_ = State::Close;
    return command(now, Cmd::CLOSE, robot_.position, 0, {0, 0, -1}, 0, 0, 0, arm.grip_force);
  }
  pending_outcome_ = robot_.stop_reason == St::STOP_LIMIT      ? GR::NO_CONTACT
                     : robot_.stop_reason == St::STOP_REJECTED ? GR::REJECTED
                                                               : GR::OVERLOAD;
  if (pending_outcome_ == GR::OVERLOAD) {
    // A collision: open the jaws first so that they let go of what they hit, then lift.
    state_ = State::Recover;
    return open_jaws(now);
  }
  state_ = State::Lift;
  lift_to_approach(now);
}

void Cycle::close(std::int64_t now) {
  state_ = State::Lift;
  lift_to_approach(now);
}

void Cycle::lift(std::int64_t now) {
  const auto& arm = config_.arm;
  if (pending_outcome_ >= 0) {
    if (robot_.position[2] < arm.approach_z - 0.01) {
      // Jammed again with the jaws open: a finger is hooked (through a ring, under a part
      // leaning on the wall). Go back down to where the fingers entered, which was free,
      // and come out once more; then the attempt has failed either way.
      state_ = State::Unhook;
      return command(now, Cmd::MOVE, stop_position_, robot_.wrist);
    }
    return attempt_failed(now, pending_outcome_);
  }
  if (robot_.stop_reason == St::STOP_OVERLOAD || robot_.stop_reason == St::STOP_BLOCKED) {
    // Jammed while lifting (no failure decided yet): let go and lift again once.
    pending_outcome_ = GR::OVERLOAD;
    state_ = State::Recover;
    return open_jaws(now);
  }
  if (!held()) return attempt_failed(now, GR::EMPTY);
  held_at_lift_ = robot_.num_held;
  first_held_ = robot_.first_held;
  transport_retries_ = 0;
  state_ = State::Transit;
  // Straight up first: a diagonal climb would cross the bin's wall lower than transit_z.
  command(now, Cmd::MOVE, {robot_.position[0], robot_.position[1], std::max(arm.transit_z, config_.cell.receive[bin_][2])},
          robot_.wrist);
}

void Cycle::recover(std::int64_t now) {
  switch (state_) {
    case State::Recover:  // jaws opened after a collision or a jam: lift
      state_ = State::Lift;
      return lift_to_approach(now);
    case State::Unhook:  // back down where the fingers entered: out once more
      state_ = State::UnhookLift;
      return lift_to_approach(now);
    default:  // UnhookLift
      return attempt_failed(now, pending_outcome_);
  }
}

void Cycle::carry(std::int64_t now) {
  const auto& arm = config_.arm;
  // The grasp beam can miss a carried part that has swung in the pads; jaws that a 60 N
  // grip cannot close are holding something too.
  const bool carried = robot_.grasp || robot_.gap >= arm.carry_min_gap;
  const auto let_go = [&] {
    // Lost (or jammed for good) on the way: open the jaws where the hand is, so a part
    // hooked on a finger (through its ring) falls here rather than into the next bin.
    state_ = State::ReleaseDropped;
    open_jaws(now);
  };
  if (!carried) return let_go();
  const auto& r = config_.cell.receive[bin_];
  const auto& p = robot_.position;
  const double over_z = std::max(arm.transit_z, r[2]);
  if (state_ == State::Transit) {
    if (robot_.stop_reason != St::STOP_REACHED) {
      // Stopped on the way: the held part ran into something (a bin wall). Up and on, twice
      // at most; a part that keeps jamming is let go where the hand is.
      if (++transport_retries_ > 2) return let_go();
      return command(now, Cmd::MOVE, {p[0], p[1], over_z + 0.05 * transport_retries_}, robot_.wrist);
    }
    if (std::abs(p[0] - r[0]) > 0.002 || std::abs(p[1] - r[1]) > 0.002)
      return command(now, Cmd::MOVE, {r[0], r[1], std::max(over_z, p[2])}, 0.0);  // across, at the height reached
    if (p[2] > r[2] + 0.001) {
      state_ = State::ToReceive;
      return command(now, Cmd::MOVE, r, 0.0);
    }
  }
  // Down at the release pose, or stopped above it where the hanging part touched the site
  // (the overload sensor): let go there, the lowest drop.
  image_bin(now, bin_);  // the arm is clear of this bin's view (checked at start-up)
  state_ = State::Release;
  open_jaws(now);
}

void Cycle::release(std::int64_t now) {
  if (state_ == State::ReleaseDropped) return attempt_failed(now, GR::DROPPED);
  ++stats_.removed_at[attempt_ - 1];
  ++stats_.image_cycles;
  ++stats_.parts_removed;
  if (held_at_lift_ >= 2) ++stats_.double_picks;
  port_.grasp_result(bin_, image_index_, attempt_, GR::SUCCESS, site_, stop_position_, held_at_lift_, first_held_,
                     now - attempt_start_);
  trace_.add(now, TaskId::Arm, EventKind::GraspResult, bin_, GR::SUCCESS);
  go_to_bin(now, 1 - bin_);
}

}  // namespace holdsite
