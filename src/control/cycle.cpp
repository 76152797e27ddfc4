#include "holdsite/control/cycle.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <holdsite/arm_command_t.hpp>
#include <holdsite/arm_status_t.hpp>
#include <holdsite/grasp_result_t.hpp>
#include <holdsite/holdsite_skip_t.hpp>
#include <holdsite/image_t.hpp>

#include "holdsite/control/designed.hpp"
#include "holdsite/error.hpp"
#include "holdsite/models.hpp"
#include "holdsite/robot_spec.hpp"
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
  both_ = config.arm.both();
  if (both_) {
    // Each tool's reach model and gripper: the jaws' as configured, the cup's from its model;
    // config_.arm is the mounted tool's, so everything that reads it follows the tool.
    for (int t = 0; t < 2; ++t) {
      const models::HandModel& h = *models::kChangerTools[t];
      ArmMotion a = config.arm;
      a.hand = h.name;
      if (t == 1) {
        a.hand_opening = h.max_opening;
        a.open_width = h.open_width;
        a.finger_size = {h.finger_thickness, h.finger_width, h.length};
        a.palm_size = {h.palm_length, h.palm_width};
      }
      tool_arm_[t] = a;
    }
    config_.arm = tool_arm_[0];
    jaws_fit_ = jaws_hold_any(config);
  }
}

AttemptTool Cycle::attempt_tool() const {
  AttemptTool t;
  t.tool = config_.arm.hand;
  t.chosen = both_;
  if (both_) t.rate = choice_.rate, t.value = choice_.value;
  t.change_seconds = attempt_change_seconds_;
  return t;
}

std::string Cycle::set_camera(int bin, const CameraModel& m) {
  camera_[bin] = m;
  return install_camera_filters(bin);
}

std::string Cycle::install_camera_filters(int bin) {
  // What is sized from the bin's camera model: the finger footprints and the designed filters.
  if (std::string e = install_finger_footprint(config_, camera_[bin], bin, vision_); !e.empty()) return e;
  return install_designed_filters(config_, camera_[bin], bin, vision_);
}

bool Cycle::jaws_closed(double gap) const {
  // Closed on something or on nothing: short of the opening by more than the fingers' settling.
  return gap < config_.arm.open_width - 0.002;
}

bool Cycle::ready(std::int64_t now, std::int64_t* since) const {
  // Ready since the later of: the event it waits for, and the moment it began to wait.
  std::int64_t t = 0;
  const bool r = ready_impl(now, &t);
  *since = std::max(t, wait_since_);
  return r;
}

bool Cycle::ready_impl(std::int64_t now, std::int64_t* since) const {
  // Past the session's cap while it waits for the vision or a frame: ready, so that the executive
  // dispatches it between two slices and run() ends the session, whatever a slice costs under
  // the CPU model (a robot wait ends by its command's own deadline, and run() checks it then).
  if ((wait_ == Wait::Vision || wait_ == Wait::Image) && stats_.start_utime >= 0 &&
      now - stats_.start_utime > config_.max_session_utime) {
    *since = stats_.start_utime + config_.max_session_utime;
    return true;
  }
  switch (wait_) {
    case Wait::Robot:
      if (state_ == State::Start || state_ == State::Resume) {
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
                    const std::array<double, 3>& dir, double max_distance, double speed, double width, double force,
                    bool abort_on_overload) {
  pending_command_ = port_.send_command(kind, p, wrist, dir, max_distance, speed, width, force, abort_on_overload);
  pending_kind_ = kind;
  if (kind == Cmd::MOVE || kind == Cmd::GUARDED_MOVE) motion_from_ = robot_.position;  // a STOP keeps it
  // Timeouts: generous bounds of what each motion can take on the robot's limits.
  double seconds = 3.0;
  if (kind == Cmd::OPEN || kind == Cmd::CLOSE) seconds = config_.arm.gripper_timeout;
  if (kind == Cmd::TOOL_PJ || kind == Cmd::TOOL_VACUUM) seconds = models::kToolChangeSeconds + 1.0;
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

double Cycle::wrist_for(int bin, const Holdsite& h, const ArmMotion& arm) const {
  const double a = deg_to_rad(h.angle_deg);
  return camera_[bin].wrist_angle(h.cx, h.cy, a, config_.cell.floor_z + arm.wrist_plane_dz);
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
  // The vacuum cup: its vacuum switch. Jaws: the grasp sensor, or the finger encoders: jaws
  // still where they closed on something after the lift (a part that slipped out would have let
  // the grip close on), or optionally jaws stopped apart at all.
  const auto& arm = config_.arm;
  if (arm.vacuum()) return robot_.vacuum;
  const bool unmoved = arm.held_gap_tolerance > 0 && closed_gap_ >= arm.carry_min_gap &&
                       jaws_closed(closed_gap_) && robot_.gap >= arm.carry_min_gap &&
                       std::abs(robot_.gap - closed_gap_) <= arm.held_gap_tolerance;
  return robot_.grasp || unmoved || (arm.held_min_gap > 0 && robot_.gap >= arm.held_min_gap);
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
  if (stats_.bin_empty[0] && stats_.bin_empty[1]) {
    if (loads_done_ + 1 >= loads_) {
      ++loads_done_;
      return finish(now);
    }
    ++epoch_;
    state_ = State::ReloadHome;
    return command(now, Cmd::MOVE, config_.cell.home, 0.0);
  }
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

std::array<double, 2> Cycle::beyond_floor(int bin, const Holdsite& h, double z) const {
  const auto p = camera_[bin].point_at_z(h.cx, h.cy, z);
  const double half = config_.cell.bin_size / 2;
  return {std::abs(p[0] - config_.cell.bin_center[bin][0]) - half, std::abs(p[1] - config_.cell.bin_center[bin][1]) - half};
}

bool Cycle::inside_bin(int bin, const Holdsite& h, const ArmMotion& arm) const {
  // On the line of sight at the wrist plane (nearly vertical: the height hardly matters).
  const auto d = beyond_floor(bin, h, config_.cell.floor_z + arm.wrist_plane_dz);
  return d[0] <= config_.cell.site_margin && d[1] <= config_.cell.site_margin;
}

bool Cycle::on_seam(int bin, const Holdsite& h, const ArmMotion& arm) const {
  const double band = config_.cell.seam_band;
  if (band <= 0) return false;
  // The seam's contrast is lit floor against a shadowed foot: with the wide camera its sites had
  // M of 10-24 grey levels (T = 10), the parts picked near a wall 26 and up (yokes; rods 61 and
  // up). A brighter bar there is a part.
  if (h.magnitude >= config_.cell.seam_below_t * config_.detector.T) return false;
  // With the camera seeing the whole opening and no seam check (42 sessions on seeds 35000-35029):
  // of the attempts within 15 mm of a wall's foot with the bar along it (within 30°), 486 found
  // nothing or hit the floor and 8 removed a part; 15-20 mm inside, 15 and 13. A rod lying along
  // the foot is out of reach anyway: one finger would go down between it and the wall.
  constexpr double kSeamAngleDeg = 30.0;
  const double cos_seam = std::cos(deg_to_rad(kSeamAngleDeg));
  const auto [dx, dy] = beyond_floor(bin, h, config_.cell.floor_z);
  const double w = wrist_for(bin, h, arm);  // the jaws close along (cos w, sin w): the bar runs across that
  // The walls at ±x run along y: a bar along one has the jaws closing along x. In a corner, where
  // two seams meet, a bar of any angle within 5 mm more: of the 60 attempts there in 60 sessions
  // on seeds 35000-35029 with the side seams checked, 56 found nothing, 3 removed a part.
  const double corner = band + 0.005;
  if (std::abs(dx) < corner && std::abs(dy) < corner) return true;
  return (std::abs(dx) < band && std::abs(std::cos(w)) > cos_seam) || (std::abs(dy) < band && std::abs(std::sin(w)) > cos_seam);
}

double Cycle::surface_z(int bin, double x, double y) const {
  const auto& cell = config_.cell;
  const double half = cell.bin_size / 2;
  const double d = std::max({std::abs(x - cell.bin_center[bin][0]) - half, std::abs(y - cell.bin_center[bin][1]) - half, 0.0});
  // A wall leaning s from vertical rises 1/tan(s) per metre outwards (vertical walls: at once).
  const double t = std::tan(deg_to_rad(cell.wall_slope_deg));
  if (t <= 1e-9) return d > 0 ? cell.floor_z + cell.wall_height : cell.floor_z;
  return cell.floor_z + std::min(d / t, cell.wall_height);
}

double Cycle::lowest_tcp_z(int bin, double x, double y, double wrist, const ArmMotion& arm) const {
  const double c[2] = {std::cos(wrist), std::sin(wrist)}, n[2] = {-c[1], c[0]};
  // The surface is the largest of planes (clipped at the walls' top), so over a rectangle it is
  // highest at a corner: the corners of the fingers' and the palm's undersides suffice.
  double z = -1e300;
  const auto box = [&](double along, double half_along, double half_across, double height_above_tcp) {
    for (double sa : {-1.0, 1.0})
      for (double sn : {-1.0, 1.0}) {
        const double a = along + sa * half_along, b = sn * half_across;
        z = std::max(z, surface_z(bin, x + a * c[0] + b * n[0], y + a * c[1] + b * n[1]) - height_above_tcp);
      }
  };
  const double t = arm.finger_size[0], w = arm.finger_size[1], len = arm.finger_size[2];
  if (arm.vacuum()) box(0.0, t / 2, w / 2, 0.0);  // the cup's lip, centred on the TCP
  else
    for (double side : {-1.0, 1.0}) box(side * (arm.open_width / 2 + t / 2), t / 2, w / 2, 0.0);
  box(0.0, arm.palm_size[0] / 2, arm.palm_size[1] / 2, len);
  return z + arm.floor_clearance;
}

std::array<double, 3> Cycle::lowest_point(int bin, const Holdsite& h, const ArmMotion& arm) const {
  // On the line of sight (nearly vertical): twice round, each with the point the last gave.
  const double wrist = wrist_for(bin, h, arm);
  auto p = camera_[bin].point_at_z(h.cx, h.cy, config_.cell.floor_z);
  for (int k = 0; k < 2; ++k) p = camera_[bin].point_at_z(h.cx, h.cy, lowest_tcp_z(bin, p[0], p[1], wrist, arm));
  return p;
}

bool Cycle::reachable(int bin, const Holdsite& h, const ArmMotion& arm) const {
  const auto low = lowest_point(bin, h, arm);
  const auto over = camera_[bin].point_at_z(h.cx, h.cy, arm.approach_z);
  for (const auto& p : {low, over})
    for (int k = 0; k < 3; ++k)
      if (p[k] < robot_spec::kEnvelopeLo[k] || p[k] > robot_spec::kEnvelopeHi[k]) return false;
  return low[2] - surface_z(bin, low[0], low[1]) <= config_.cell.reach_allowance;
}

int Cycle::peek_site(int tool) {
  // Holdsites outside the bin (a part leaning over the rim, one fallen beside the bin) are not
  // tried: a grasp there jams the hand against the wall. Nor is the seam at a wall's foot
  // (on_seam), which the camera sees as a bar: like a site outside, it is no part, and an image
  // of only such sites does not count as an image cycle. Nor are those the hand cannot reach
  // (a finger or the palm would meet a wall first). Each is remembered as a failure, so the
  // failure memory retires it and the bin can still be found empty. With both tools each
  // tool's sites are judged by that tool's reach model, and remembered in its own memory.
  VisionTask::Result& list = tool == 1 ? cup_result_ : result_;
  int& next = tool == 1 ? next_cup_ : next_site_;
  const ArmMotion& arm = both_ ? tool_arm_[tool] : config_.arm;
  int found = -1;
  while (next < list.count) {
    const Holdsite& h = list.holdsites[next];
    if (triable(bin_, h, arm)) {
      found = next;
      break;
    }
    ++next;
    const bool seam = on_seam(bin_, h, arm);
    const bool inside = !seam && inside_bin(bin_, h, arm);
    vision_.report_failure(bin_, static_cast<int>(std::lround(h.cx)), static_cast<int>(std::lround(h.cy)), tool);
    // Logged, so that a replay's failure memory takes the same sites (it cannot redo the reach).
    port_.skipped(bin_, image_index_, inside ? holdsite_skip_t::UNREACHABLE : seam ? holdsite_skip_t::ON_SEAM : holdsite_skip_t::OUTSIDE_BIN, h);
    if (inside) {
      ++stats_.unreachable;
      ++unreachable_in_image_;
    } else {
      ++stats_.outside_bin;
    }
  }
  // A failed attempt stirs the pile around it, so the image no longer shows what lies there: on
  // tuning seeds (depth) a next attempt within 56 mm of a failed one succeeded 1 time in 11, one
  // farther 11 in 26 (docs/results.md). With [session] retry_distance set, the first site of the
  // list far from every failed attempt is tried first, moved up in place; if there is none, the
  // list's order stands.
  if (found >= 0 && failed_count_ > 0 && near_failed(list.holdsites[found])) {
    for (int j = found + 1; j < list.count; ++j) {
      const Holdsite& h = list.holdsites[j];
      if (near_failed(h) || !triable(bin_, h, arm)) continue;
      const Holdsite far = h;
      for (int k = j; k > found; --k) list.holdsites[k] = list.holdsites[k - 1];
      list.holdsites[found] = far;
      break;
    }
  }
  return found;
}

bool Cycle::near_failed(const Holdsite& h) const {
  const double r = config_.retry_distance;
  if (r <= 0) return false;
  const auto p = camera_[bin_].point_at_z(h.cx, h.cy, config_.cell.floor_z);
  for (int i = 0; i < failed_count_; ++i)
    if (std::hypot(p[0] - failed_at_[static_cast<std::size_t>(i)][0], p[1] - failed_at_[static_cast<std::size_t>(i)][1]) < r) return true;
  return false;
}

bool Cycle::next_site() {
  if (!both_) {
    if (peek_site(0) < 0) return false;
    site_ = result_.holdsites[next_site_++];
    site_tool_ = 0;
    return true;
  }
  // The best remaining site of each tool; the chooser takes one of them by the tools' rates.
  int at[2] = {jaws_fit_ ? peek_site(0) : -1, peek_site(1)};
  // A jaw site more like a part the jaws cannot close on (the cylinder, [rescore] veto_wide) is no
  // jaw site: the jaws get one only as a last resort, when the image before had nothing either
  // tool could try, rather than the bin be given up with the pile unstirred. Dropped outright,
  // such sites left one fresh session of ten with 18 parts where the jaws alone had left 1; tried
  // whenever the cup had no site, their failures filled the jaws' failure memory until it masked
  // the rods too (docs/results.md).
  if (at[0] >= 0 && result_.holdsites[at[0]].score == VisionTask::kVetoedScore && (at[1] >= 0 || outside_only_[bin_] == 0))
    at[0] = -1;
  choice_ = choose_tool(config_.tools, tally_, mounted_, {at[0] >= 0, at[1] >= 0});
  if (choice_.tool < 0) return false;
  site_tool_ = choice_.tool;
  site_ = site_tool_ == 1 ? cup_result_.holdsites[next_cup_++] : result_.holdsites[next_site_++];
  return true;
}

void Cycle::change_tool(std::int64_t now) {
  if (state_ == State::ToolLetGo) {
    // Opened (the cup vented) over the bin: a part the sensors missed, still between the jaws or
    // on the lip, falls back where it came from rather than into the tool's nest (which refuses it).
    // A change may follow a failed attempt with the tool still low in the pile: straight up to
    // transit_z first, as a carry does, not a slant through the parts and the bin's wall (seen:
    // "could not reach the tool stand", stopped 4-6 cm into the bin).
    state_ = State::ToolRise;
    return command(now, Cmd::MOVE, {robot_.position[0], robot_.position[1], std::max(robot_.position[2], config_.arm.transit_z)},
                   robot_.wrist);
  }
  if (state_ == State::ToolRise) {
    // A rise that stopped short (caught on a part) still tries the stand; that move's own end says.
    state_ = State::ToStation;
    return command(now, Cmd::MOVE, {models::kToolStation[0], models::kToolStation[1], models::kToolStation[2]}, 0.0);
  }
  if (state_ == State::ToStation) {
    if (robot_.stop_reason != St::STOP_REACHED) {
      char buf[200];
      std::snprintf(buf, sizeof buf, "the robot could not reach the tool stand (it stopped at (%.3f, %.3f, %.3f) m)", robot_.position[0],
                    robot_.position[1], robot_.position[2]);
      return finish(now, buf);
    }
    state_ = State::ChangeTool;
    return command(now, site_tool_ == 1 ? Cmd::TOOL_VACUUM : Cmd::TOOL_PJ, robot_.position);
  }
  if (robot_.stop_reason != St::STOP_REACHED)
    return finish(now, std::string("the tool changer did not mount the ") + models::kChangerTools[site_tool_]->name +
                           " tool at the tool stand" + (robot_.reason.empty() ? "" : ": " + robot_.reason));
  mounted_ = site_tool_;
  config_.arm = tool_arm_[mounted_];
  ++stats_.tool_changes;
  stats_.tool_change_utime += now - change_start_;
  pending_change_seconds_ = utime_to_seconds(now - change_start_);
  begin_attempt(now);
}

void Cycle::begin_attempt(std::int64_t now) {
  closed_gap_ = -1;
  if (both_ && site_tool_ != mounted_) {
    // The other tool: to the stand (wrist 0, as its nests take a tool), change there, then the
    // attempt proper, whose time starts after the change (the change is counted on its own).
    change_start_ = now;
    state_ = State::ToolLetGo;
    return open_jaws(now);
  }
  attempt_change_seconds_ = pending_change_seconds_;
  pending_change_seconds_ = 0;
  if (both_) ++stats_.tool_attempts[site_tool_];
  ++stats_.attempts;
  attempt_start_ = now;
  pending_outcome_ = -1;
  held_at_lift_ = 0;
  first_held_ = -1;
  attempt_travel_ = 0;
  attempt_refused_ = false;
  trace_.add(now, TaskId::Arm, EventKind::Attempt, bin_, attempt_);
  auto p = camera_[bin_].point_at_z(site_.cx, site_.cy, config_.arm.approach_z);
  state_ = State::Approach;
  command(now, Cmd::MOVE, p, wrist_for(bin_, site_));
}

void Cycle::attempt_failed(std::int64_t now, int outcome) {
  // Where the grasp was aimed (the refined centre): replay reads the same from the logged result.
  vision_.report_failure(bin_, static_cast<int>(std::lround(site_.cx)), static_cast<int>(std::lround(site_.cy)), site_tool_);
  if (failed_count_ < static_cast<int>(failed_at_.size())) {
    const auto p = camera_[bin_].point_at_z(site_.cx, site_.cy, config_.cell.floor_z);
    failed_at_[static_cast<std::size_t>(failed_count_++)] = {p[0], p[1]};
  }
  if (both_) ++tally_[site_tool_].attempts;
  // Stuck: no motion of the attempt moved the hand (blocked at once, or refused). Not a site
  // that failed where the last one did: the same holdsite tried again ends at the same approach
  // point after a whole descent and lift, and is the failure memory's to retire.
  const bool still = attempt_travel_ < kStill;
  stuck_ = still ? stuck_ + 1 : 0;
  port_.grasp_result(bin_, image_index_, attempt_, outcome, site_, stop_position_, held_at_lift_, first_held_,
                     now - attempt_start_, attempt_tool());
  trace_.add(now, TaskId::Arm, EventKind::GraspResult, bin_, outcome);
  ++epoch_;
  if (stuck_ >= kStuckLimit) {
    // Every command refused, or every motion blocked and the back-offs with them: nothing the
    // controller can command moves the robot.
    const auto& p = robot_.position;
    char buf[200];
    std::snprintf(buf, sizeof buf, "the robot is stuck at (%.3f, %.3f, %.3f) m: %d attempts in a row failed without "
                  "any of their motions moving it", p[0], p[1], p[2], kStuckLimit);
    return finish(now, buf);
  }
  // A stuck approach (not a refused one: that is the holdsite's, out of reach) is not tried
  // again from where it stuck: back off to HOME, image this bin anew and work the other bin,
  // as after an image's last attempt.
  const bool back_off = still && !attempt_refused_;
  if (!back_off && attempt_ < config_.max_attempts && next_site()) {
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
  if (pending_kind_ == Cmd::MOVE || pending_kind_ == Cmd::GUARDED_MOVE) {
    const auto& p = robot_.position;
    const auto& q = motion_from_;
    attempt_travel_ = std::max(attempt_travel_, std::sqrt(std::pow(p[0] - q[0], 2) + std::pow(p[1] - q[1], 2) + std::pow(p[2] - q[2], 2)));
  }
  if (robot_.stop_reason == St::STOP_REJECTED) attempt_refused_ = true;
  return true;
}

void Cycle::run(std::int64_t now) {
  if (wait_ == Wait::Robot && state_ != State::Start && state_ != State::Resume && !command_ended(now)) return;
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
    case State::UnhookLift:
    case State::UnhookClose:
    case State::UnhookCloseLift: return recover(now);
    case State::Transit:
    case State::ToReceive:
    case State::LayBack:
    case State::LayDown: return carry(now);
    case State::Release:
    case State::ReleaseDropped: return release(now);
    case State::ToolLetGo:
    case State::ToolRise:
    case State::ToStation:
    case State::ChangeTool: return change_tool(now);
    case State::Retreat:
      image_bin(now, bin_);
      return go_to_bin(now, 1 - bin_);
    case State::Resume:
    case State::ResumeStopped:
    case State::ResumeCarryUp:
    case State::ResumeCarryAcross:
    case State::ResumeCarryDown:
    case State::ResumeRelease:
    case State::ResumeLetGo:
    case State::ResumeUp:
    case State::ResumeHome: return resume_step(now);
    case State::ReloadHome:
    case State::Reload: return reload_step(now);
    case State::Finished: return;
  }
}

CyclePosition Cycle::position() const {
  CyclePosition p;
  p.bin = bin_;
  for (int b = 0; b < 2; ++b) p.consumed_index[b] = consumed_index_[b], p.outside_only[b] = outside_only_[b];
  p.loads_done = loads_done_;
  p.releasing = releasing_;
  p.attempt = attempt_;
  if (releasing_) {
    p.image_index = image_index_;
    p.site_cx = site_.cx, p.site_cy = site_.cy, p.site_angle_deg = site_.angle_deg;
    p.stop_position = stop_position_;
    p.held_at_lift = held_at_lift_, p.first_held = first_held_;
    p.attempt_start = attempt_start_;
  }
  p.reloading = reloading_;
  p.reload_command = reload_command_;
  return p;
}

void Cycle::resume(const CameraModel& a, const CameraModel& b, const CycleStats& stats, const CyclePosition& p) {
  for (int k = 0; k < 2; ++k)
    if (const std::string e = set_camera(k, k ? b : a); !e.empty()) throw ConfigError("resume: " + e);
  stats_ = stats;
  bin_ = p.bin == 1 ? 1 : 0;
  for (int k = 0; k < 2; ++k) consumed_index_[k] = p.consumed_index[k], outside_only_[k] = p.outside_only[k];
  loads_done_ = p.loads_done;
  releasing_ = p.releasing;
  attempt_ = std::clamp(p.attempt, 1, 3);
  if (releasing_) {
    image_index_ = p.image_index;
    site_ = Holdsite{};
    site_.cx = p.site_cx, site_.cy = p.site_cy, site_.angle_deg = p.site_angle_deg;
    stop_position_ = p.stop_position;
    held_at_lift_ = p.held_at_lift, first_held_ = p.first_held;
    attempt_start_ = p.attempt_start;
  }
  reloading_ = p.reloading;
  reload_command_ = p.reload_command;
  state_ = State::Resume;
  wait_ = Wait::Robot;
  resumed_ = true;
}

void Cycle::restart_images(std::int64_t now, int bin) {
  image_bin(now, 0);
  image_bin(now, 1);
  startup_ = true;  // no overrun: both analyses start now, as at the session's start
  ++epoch_;
  go_to_bin(now, bin);
}

void Cycle::resume_step(std::int64_t now) {
  const auto& arm = config_.arm;
  const auto& p = robot_.position;
  const auto& r = config_.cell.receive[bin_];
  const double over_z = std::max(arm.transit_z, r[2]);
  const bool reached = robot_.stop_reason == St::STOP_REACHED;
  // Held: jaws closed on something. The grasp beam alone is not enough here: open jaws lowered
  // into the pile have parts between them too.
  const bool vacuum = arm.vacuum();
  const bool closed = vacuum || jaws_closed(robot_.gap);
  const bool sensed = vacuum ? robot_.vacuum : robot_.grasp;
  const bool holding = closed && (sensed || (!vacuum && robot_.gap >= arm.carry_min_gap));
  switch (state_) {
    case State::Resume:
      // The cell executes commands in id order and a RELOAD at once: if its id is among those
      // executed, the bins hold the new load, and the checkpoint's empty bins are not to be
      // reloaded again; if not, the cycle reloads them as the dead controller was about to.
      if (reloading_ && robot_.command_id >= reload_command_) reloaded();
      reloading_ = false;
      // Whatever the dead controller had commanded is stopped first; the cell held the world
      // still meanwhile (no simulated time passes without a GRANT).
      state_ = State::ResumeStopped;
      return command(now, Cmd::STOP, p);
    case State::ResumeStopped:
      if (closed && sensed) {
        state_ = State::ResumeCarryUp;
        return command(now, Cmd::MOVE, {p[0], p[1], std::max(over_z, p[2])}, robot_.wrist);
      }
      if (releasing_) {
        // The dead controller had sent the release at the site and the hand no longer holds the
        // part: it was delivered, and its grasp_result is the one the dead controller would have
        // published.
        delivered(now);
        ++epoch_;
      }
      if (closed) {
        state_ = State::ResumeLetGo;
        return open_jaws(now);
      }
      state_ = State::ResumeUp;
      return command(now, Cmd::MOVE, {p[0], p[1], std::max(arm.transit_z, p[2])}, robot_.wrist);
    case State::ResumeCarryUp:
    case State::ResumeCarryAcross:
    case State::ResumeCarryDown:
      if (!reached || !holding) {
        // Stopped on the way (the part hit something) or lost: let go where the hand is.
        state_ = State::ResumeLetGo;
        return open_jaws(now);
      }
      if (state_ == State::ResumeCarryUp) {
        state_ = State::ResumeCarryAcross;
        return command(now, Cmd::MOVE, {r[0], r[1], p[2]}, 0.0);
      }
      if (state_ == State::ResumeCarryAcross) {
        state_ = State::ResumeCarryDown;
        return command(now, Cmd::MOVE, r, 0.0);
      }
      state_ = State::ResumeRelease;
      return open_jaws(now);
    case State::ResumeRelease:
      // The attempt the dead controller had begun; its statistics were not checkpointed yet
      // (unless it was releasing this part already), so it is counted here, at a first attempt.
      // Only a release the checkpoint holds has a grasp_result (its holdsite and image): the
      // other attempt's are not known here.
      if (releasing_) {
        delivered(now);
      } else {
        ++stats_.attempts;
        count_success(1);
      }
      ++epoch_;  // a checkpoint with it: a kill on the way HOME must not lose the count
      state_ = State::ResumeHome;
      return command(now, Cmd::MOVE, config_.cell.home, 0.0);
    case State::ResumeLetGo:
      state_ = State::ResumeUp;
      return command(now, Cmd::MOVE, {p[0], p[1], std::max(arm.transit_z, p[2])}, robot_.wrist);
    case State::ResumeUp:
      state_ = State::ResumeHome;
      return command(now, Cmd::MOVE, config_.cell.home, 0.0);
    default:  // ResumeHome
      if (!reached) return finish(now, "the robot could not reach HOME after the controller resumed");
      return restart_images(now, bin_);
  }
}

void Cycle::reload_step(std::int64_t now) {
  if (state_ == State::ReloadHome) {
    if (robot_.stop_reason != St::STOP_REACHED) return finish(now, "the robot could not reach HOME before a reload");
    state_ = State::Reload;
    command(now, Cmd::RELOAD, config_.cell.home);
    // Checkpointed before it leaves: a controller killed after the cell has reloaded, and before
    // the next checkpoint, must not resume to bins it believes empty and reload them once more.
    reloading_ = true;
    reload_command_ = pending_command_;
    ++epoch_;
    return;
  }
  reloading_ = false;
  if (robot_.stop_reason == St::STOP_REJECTED) return finish(now, "the cell refused to reload its bins (holdsite-sim --reload)");
  reloaded();
  restart_images(now, 0);
}

void Cycle::reloaded() {
  ++loads_done_;
  for (int b = 0; b < 2; ++b) {
    stats_.bin_empty[b] = false;
    outside_only_[b] = 0;
    vision_.memory_for_restore(b).clear();  // a new pile: the old failures are not in it
    vision_.cup_memory_for_restore(b).clear();
  }
}

void Cycle::request_calibration(std::int64_t now) {
  // As a real cell calibrates: the hand holds the dot target (on its bracket, calibration.mount
  // from the TCP) at both planes over each bin in turn, and each picture is asked for with the
  // hand there; where the dots are comes from the robot's own reported position. A loaded
  // calibration file skips all of it.
  const auto& cal = config_.calibration;
  if (calib_step_ == 0) {
    if (robot_.stop_reason != St::STOP_REACHED) return finish(now, "the robot could not reach HOME");
    if (preloaded_[0] && preloaded_[1]) {
      state_ = State::StartImages;
      return calibrate(now);
    }
  } else {
    const int k = calib_step_ - 1, b = k / 2, p = k % 2;
    if (robot_.stop_reason != St::STOP_REACHED) {
      char buf[200];
      std::snprintf(buf, sizeof buf, "camera %c: the robot could not hold the calibration target at z = %.3f m (it stopped at (%.3f, %.3f, %.3f) m)",
                    b ? 'B' : 'A', p ? cal.z_high : cal.z_low, robot_.position[0], robot_.position[1], robot_.position[2]);
      return finish(now, buf);
    }
    calib_pose_[b][p] = {robot_.position[0], robot_.position[1], robot_.position[2], robot_.wrist};
    // The mount turns with the wrist about z: its height is the same at any wrist angle.
    const int id = port_.request_image(b, holdsite::image_t::KIND_CALIBRATION, robot_.position[2] + cal.mount[2]);
    want_frame();
    trace_.add(now, TaskId::Arm, EventKind::ImageRequest, b, id);
  }
  if (calib_step_ < 4) {
    // The next pose; the picture above was exposed before this motion begins (the cell serves a
    // request when it arrives and moves the arm only when the clock is granted).
    const int b = calib_step_ / 2, p = calib_step_ % 2;
    ++calib_step_;
    const auto& c = config_.cell.bin_center[b];
    const double z = p ? cal.z_high : cal.z_low;
    return command(now, Cmd::MOVE, {c[0] - cal.mount[0], c[1] - cal.mount[1], z - cal.mount[2]}, 0.0);
  }
  state_ = State::StartImages;
  command(now, Cmd::MOVE, config_.cell.home, 0.0);
}

void Cycle::calibrate(std::int64_t now) {
  const auto& cell = config_.cell;
  const auto& cal = config_.calibration;
  if (!(preloaded_[0] && preloaded_[1])) {
    if (robot_.stop_reason != St::STOP_REACHED) return finish(now, "the robot could not bring the calibration target back to HOME");
    if (!(calib_have_[0][0] && calib_have_[0][1] && calib_have_[1][0] && calib_have_[1][1])) {
      wait_ = Wait::Image;  // back here when the last picture has come
      wait_since_ = now;
      return;
    }
    for (int b = 0; b < 2; ++b) {
      const int w = config_.image_width, h = config_.image_height;
      try {
        std::vector<Correspondence> dots[2];
        for (int p = 0; p < 2; ++p) {
          // The dots where the robot says the hand was: its reported TCP plus the mount turned by its wrist.
          const auto& q = calib_pose_[b][p];
          const double cw = std::cos(q[3]), sw = std::sin(q[3]);
          CalibrationTarget t = cal.target;
          t.center_x = q[0] + cw * cal.mount[0] - sw * cal.mount[1];
          t.center_y = q[1] + sw * cal.mount[0] + cw * cal.mount[1];
          dots[p] = match_target(find_dots(Gray8View(calib_[b][p].data(), w, h), t.dark_dots), t);
        }
        camera_[b] = CameraModel::fit(calib_pose_[b][0][2] + cal.mount[2], dots[0], calib_pose_[b][1][2] + cal.mount[2], dots[1]);
      } catch (const CalibrationError& e) {
        return finish(now, std::string("camera ") + (b ? "B" : "A") + ": " + e.what());
      }
      ++stats_.calibrations;
      trace_.add(now, TaskId::Arm, EventKind::Calibrated, b,
                 static_cast<std::int64_t>(std::lround(1e6 * std::max(camera_[b].rms_residual(0), camera_[b].rms_residual(1)))));
    }
  }
  // Fitted here or loaded from a calibration file: either way the designed filters are made now,
  // at the scale of the model the session will use.
  for (int b = 0; b < 2; ++b)
    if (const std::string e = install_camera_filters(b); !e.empty()) return finish(now, e);
  for (int b = 0; b < 2; ++b) {
    if (!clear_of_view(b, cell.home)) return finish(now, std::string("cell.home is inside camera ") + (b ? "B" : "A") + "'s view");
    if (!clear_of_view(b, cell.receive[b]))
      return finish(now, std::string("cell.receive of bin ") + (b ? "B" : "A") + " is inside that camera's view");
  }
  stats_.start_utime = now;
  restart_images(now, 0);
}

void Cycle::defer_edge_sites(int bin, VisionTask::Result& list) const {
  // Near a wall's foot or up a wall a grasp succeeds less often than in the open: on seeds
  // 35000-35029 with the camera seeing the walls, 40 % of the attempts within 15 mm of the
  // floor's edge or beyond removed a part, 82 % in the open. Tried last, they do not spend the
  // image cycles of a pile that still offers better sites, and they still empty the bin.
  const double band = config_.cell.edge_last;
  if (band <= 0 || list.count < 2) return;
  // A stable partition through a buffer of the list's own size (std::stable_partition may take
  // one from the heap, every image).
  Holdsite edge[VisionTask::kMaxHoldsites];
  int open = 0, edges = 0;
  for (int i = 0; i < list.count; ++i) {
    const auto d = beyond_floor(bin, list.holdsites[i], config_.cell.floor_z);
    if (d[0] <= -band && d[1] <= -band)  // in the open
      list.holdsites[open++] = list.holdsites[i];
    else
      edge[edges++] = list.holdsites[i];
  }
  std::copy(edge, edge + edges, list.holdsites + open);
}

void Cycle::take_holdsites(std::int64_t now) {
  result_ = vision_.result(bin_);
  if (both_) cup_result_ = vision_.cup_result(bin_);
  defer_edge_sites(bin_, result_);
  if (both_) defer_edge_sites(bin_, cup_result_);
  consumed_index_[bin_] = result_.image_index;
  image_index_ = result_.image_index;
  startup_ = false;
  ++stats_.images;
  // With both tools a bin is empty when neither filter finds a site in it (the cup's alone when
  // the jaws hold none of the bin's parts: their filter finds crests on the cylinders).
  if (both_ ? (result_.empty || !jaws_fit_) && cup_result_.empty : result_.empty) {
    stats_.bin_empty[bin_] = true;
    trace_.add(now, TaskId::Arm, EventKind::BinEmpty, bin_, image_index_);
    return go_to_bin(now, 1 - bin_);
  }
  vision_.needed_next(1 - bin_);
  attempt_ = 1;
  next_site_ = 0;
  next_cup_ = 0;
  failed_count_ = 0;
  unreachable_in_image_ = 0;
  if (!next_site()) {
    // Every holdsite lay outside the bin or out of reach, or none was proposed from a frame that
    // shows parts (the vision's empty verdict: the cup's tops all remembered failures, tilted, or
    // under other parts; the memory's inhibitions count down image by image): no attempt; a new
    // image. An image
    // with a holdsite inside the bin that the hand cannot reach still counts as an image
    // cycle, one that removed nothing (skipping it must not raise p1). The memory retires
    // what it can, but a pile leaning over the rim can offer more sites than it holds: after
    // kOutsideOnly such images in a row what is left is out of reach, and the bin counts as
    // empty (parts_left says how many stayed).
    if (unreachable_in_image_ > 0) {
      ++stats_.image_cycles;
      ++stats_.not_removed;
    }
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
    if (jaws_closed(robot_.gap)) {
      state_ = State::Open;
      return open_jaws(now);
    }
  } else if (robot_.stop_reason != St::STOP_REACHED) {  // the OPEN over the holdsite
    return attempt_failed(now, GR::REJECTED);
  }
  // Over the holdsite, jaws open: down its line of sight until the proximity sensor trips.
  // At most down to where a finger or the palm would meet the bin (the floor, or a wall near it).
  auto los = camera_[bin_].line_of_sight(site_.cx, site_.cy);
  const double floor = lowest_point(bin_, site_)[2];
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
      // Not below the reach model's lowest point: the fingers stay off the floor and the walls.
      auto los = camera_[bin_].line_of_sight(site_.cx, site_.cy);
      state_ = State::Deepen;
      const auto& p = robot_.position;
      const auto& d = los.direction;
      const double depth = std::clamp((p[2] - lowest_point(bin_, site_)[2]) / -d[2], 0.0, arm.grasp_depth);
      return command(now, Cmd::MOVE, {p[0] + d[0] * depth, p[1] + d[1] * depth, p[2] + d[2] * depth}, robot_.wrist);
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
  closed_gap_ = robot_.gap;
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
    case State::UnhookLift:
      // Still held down with the jaws open: an open finger is hooked under a part (seen: under a
      // cylinder, 176 N on the hand, every move stopped at once, the session stopped with the
      // robot wedged in the pile). Closing the jaws draws the finger out from under it.
      if (!config_.arm.vacuum() && robot_.position[2] < config_.arm.approach_z - 0.01) {
        state_ = State::UnhookClose;
        return command(now, Cmd::CLOSE, robot_.position, 0, {0, 0, -1}, 0, 0, 0, config_.arm.grip_force);
      }
      return attempt_failed(now, pending_outcome_);
    case State::UnhookClose:  // closed (on nothing, or on what it was hooked on): out once more
      state_ = State::UnhookCloseLift;
      return lift_to_approach(now);
    default:  // UnhookCloseLift
      return attempt_failed(now, pending_outcome_);
  }
}

void Cycle::carry(std::int64_t now) {
  const auto& arm = config_.arm;
  // The grasp beam can miss a carried part that has swung in the pads; jaws that a 60 N
  // grip cannot close are holding something too.
  const bool carried = arm.vacuum() ? robot_.vacuum : robot_.grasp || robot_.gap >= arm.carry_min_gap;
  const auto let_go = [&] {
    // Lost (or jammed for good) on the way: open the jaws where the hand is, so a part
    // hooked on a finger (through its ring) falls here rather than into the next bin.
    state_ = State::ReleaseDropped;
    open_jaws(now);
  };
  const auto& r = config_.cell.receive[bin_];
  const auto& p = robot_.position;
  if (state_ == State::LayBack) {
    state_ = State::LayDown;
    return command(now, Cmd::MOVE, lay_path(lay_touch_, robot_.wrist)[1], robot_.wrist, {0, 0, -1}, 0, 0, 0, 0, false);
  }
  // LayDown: the part's foot is on the plate, wherever the push stopped; a grasp beam that lost
  // it as it pivoted is no drop.
  if (state_ != State::LayDown && !carried) return let_go();
  const double over_z = std::max(arm.transit_z, r[2]);
  if (state_ == State::Transit) {
    if (robot_.stop_reason != St::STOP_REACHED) {
      // Stopped on the way: the held part ran into something (a bin wall). Up and on, twice
      // at most; a part that keeps jamming is let go where the hand is.
      if (++transport_retries_ > 2) return let_go();
      return command(now, Cmd::MOVE, {p[0], p[1], over_z + 0.05 * transport_retries_}, robot_.wrist);
    }
    const double w = release_wrist(robot_.wrist);
    if (std::abs(p[0] - r[0]) > 0.002 || std::abs(p[1] - r[1]) > 0.002)
      return command(now, Cmd::MOVE, {r[0], r[1], std::max(over_z, p[2])}, w);  // across, at the height reached
    if (p[2] > r[2] + 0.001) {
      state_ = State::ToReceive;
      return command(now, Cmd::MOVE, r, w);
    }
  }
  if (state_ == State::ToReceive && arm.lay_down && !arm.vacuum() && p[2] > r[2] + kLayMinHeight) {
    // Stopped above the release pose by the part touching the plate: it hangs from the pads,
    // nearly upright (a rod held near one end). Opened here it stands on its foot and topples,
    // sliding off the plate: 7 of the 16 such rods on seeds 0-9 and 1000-1009. Laid down it
    // lands lying. Pushed, not guarded: the foot on the plate keeps the overload sensor
    // tripped. Only where the hand stays clear of the camera's view (the image below).
    const auto path = lay_path(p, robot_.wrist);
    if (clear_of_view(bin_, path[0]) && clear_of_view(bin_, path[1])) {
      lay_touch_ = p;
      state_ = State::LayBack;
      return command(now, Cmd::MOVE, path[0], robot_.wrist, {0, 0, -1}, 0, 0, 0, 0, false);
    }
  }
  // Down at the release pose, or stopped above it where the hanging part touched the site
  // (the overload sensor): let go there, the lowest drop.
  image_bin(now, bin_);  // the arm is clear of this bin's view (checked at start-up)
  state_ = State::Release;
  releasing_ = true;
  ++epoch_;  // checkpointed: a controller that dies before the OPEN is done still counts this part
  open_jaws(now);
}

std::array<std::array<double, 3>, 2> Cycle::lay_path(const std::array<double, 3>& touch, double wrist) const {
  // Across the closing direction: the direction the held part pivots in the pads. Back 1.5 times
  // the height h first, then forward to above the touch while lowering by h (1.5 across to 1
  // down), so the foot drags behind and the part tips over towards the motion, and it lands
  // where it touched: over the plate's middle. Replayed from the cell's saved state at seven
  // such touches (seeds 4, 7, 1000, 1001, 20, 25), laid down they stayed on the plate in 16 of 16
  // trials against 4 of 16 opened at the touch; slopes of 1:1 and 0.5:1 or no step back lost one
  // to three of the first four. Ending h ahead of the touch (session 15) kept the replays but
  // not the sessions: the laid part lay towards the plate's corner, and on fresh seeds
  // 45000-45029 20 parts left the plate against 12 ending here (docs/results.md).
  return lay_down_path(touch, wrist, config_.cell.receive[bin_][2]);
}

std::array<std::array<double, 3>, 2> Cycle::lay_down_path(const std::array<double, 3>& touch, double wrist, double release_z) {
  const double h = touch[2] - release_z;
  const double ux = -std::sin(wrist), uy = std::cos(wrist);
  const double back = kLayBack * h, ahead = kLayAhead * h;
  return {{{touch[0] - back * ux, touch[1] - back * uy, touch[2]},
           {touch[0] + ahead * ux, touch[1] + ahead * uy, release_z}}};
}

double Cycle::release_wrist(double wrist) const {
  // The plate is square: any of release_wrist_deg + k·90° lays the part the same way, so the
  // one nearest the carry's wrist costs the least turning. Inside ±π (the wrist's range).
  const double q = kPi / 2, base = deg_to_rad(config_.arm.release_wrist_deg);
  double w = base + q * std::round((wrist - base) / q);
  while (w > kPi) w -= q;
  while (w < -kPi) w += q;
  return w;
}

void Cycle::count_success(int attempt) {
  ++stats_.removed_at[std::clamp(attempt, 1, 3) - 1];
  ++stats_.image_cycles;
  ++stats_.parts_removed;
}

void Cycle::release(std::int64_t now) {
  if (state_ == State::ReleaseDropped) return attempt_failed(now, GR::DROPPED);
  delivered(now);
  ++epoch_;
  go_to_bin(now, 1 - bin_);
}

void Cycle::delivered(std::int64_t now) {
  releasing_ = false;
  count_success(attempt_);
  if (held_at_lift_ >= 2) ++stats_.double_picks;
  if (both_) ++tally_[site_tool_].attempts, ++tally_[site_tool_].successes, ++stats_.tool_successes[site_tool_];
  port_.grasp_result(bin_, image_index_, attempt_, GR::SUCCESS, site_, stop_position_, held_at_lift_, first_held_,
                     now - attempt_start_, attempt_tool());
  trace_.add(now, TaskId::Arm, EventKind::GraspResult, bin_, GR::SUCCESS);
}

}  // namespace holdsite
