#include <algorithm>
#include <cmath>

#include <holdsite/arm_command_t.hpp>
#include <holdsite/arm_status_t.hpp>
#include <holdsite/camera_request_t.hpp>
#include <holdsite/clock_t.hpp>
#include <holdsite/cycle_stats_t.hpp>
#include <holdsite/grasp_result_t.hpp>
#include <holdsite/holdsite_list_t.hpp>
#include <holdsite/image_t.hpp>

#include "holdsite/cycle.hpp"
#include "holdsite/transport.hpp"

namespace holdsite {

namespace {
constexpr double kPi = 3.14159265358979323846;
}

Controller::Controller(const ControllerConfig& config, Transport& transport, std::size_t trace_capacity)
    : config_((config.validate(), config)),
      transport_(transport),
      trace_(trace_capacity),
      vision_(config.detector, config.memory, config.cpu, config.image_width, config.image_height, trace_,
              config.vision_method, 1, config.rescore),
      cycle_(config_, vision_, *this, trace_),
      executive_(cycle_, vision_, trace_, config.executive) {
  transport_.subscribe_raw(channel::kClock, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_clock(d, n); });
  transport_.subscribe_raw(channel::kArmStatus, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_status(d, n); });
  for (const char* ch : channel::kCamera)
    transport_.subscribe_raw(ch, [this](const std::string&, const std::uint8_t* d, std::size_t n) { on_image(d, n); });
}

Controller::~Controller() = default;

int Controller::send_command(int kind, const std::array<double, 3>& position, double wrist,
                             const std::array<double, 3>& direction, double max_distance, double speed, double width,
                             double force) {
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
  c.abort_on_overload = true;
  transport_.publish(channel::kArmCommand, c);
  return c.command_id;
}

int Controller::request_image(int bin, int kind, double calibration_z) {
  holdsite::camera_request_t r{};
  r.utime = executive_.now();
  r.request_id = next_request_++;
  r.bin = static_cast<std::int8_t>(bin);
  r.kind = static_cast<std::int8_t>(kind);
  r.calibration_z = calibration_z;
  transport_.publish(channel::kCameraRequest, r);
  return r.request_id;
}

void Controller::grasp_result(int bin, int image_index, int attempt, int outcome, const Holdsite& h,
                              const std::array<double, 3>& stop_position, int num_parts, int part_id,
                              std::int64_t attempt_utime) {
  holdsite::grasp_result_t g{};
  g.utime = executive_.now();
  g.bin = static_cast<std::int8_t>(bin);
  g.image_index = image_index;
  g.attempt = static_cast<std::int8_t>(attempt);
  g.outcome = static_cast<std::int8_t>(outcome);
  g.x_px = h.cx;
  g.y_px = h.cy;
  g.angle_rad = h.angle_deg * kPi / 180.0;
  for (int i = 0; i < 3; ++i) g.stop_position[i] = stop_position[static_cast<std::size_t>(i)];
  g.num_parts = static_cast<std::int16_t>(num_parts);
  g.part_id = part_id;
  g.attempt_utime = attempt_utime;
  transport_.publish(channel::kGrasp, g);
}

void Controller::publish_grant(std::int64_t until, bool stop_on_event) {
  holdsite::clock_t c{};
  c.utime = executive_.now();
  c.kind = holdsite::clock_t::GRANT;
  c.sequence = grant_seq_;
  c.until_utime = until;
  c.stop_on_event = stop_on_event;
  c.step_utime = 0;
  transport_.publish(channel::kClock, c);
}

void Controller::on_clock(const std::uint8_t* data, std::size_t size) {
  holdsite::clock_t c{};
  if (!decode(data, size, c) || c.kind != holdsite::clock_t::TICK) return;
  if (c.sequence <= last_tick_seq_) {
    // A repeat: our GRANT may have been lost; send it again.
    if (grant_seq_ > 0 && c.sequence == grant_seq_ && !finished_) publish_grant(last_grant_until_, last_grant_stop_);
    return;
  }
  if (c.sequence != grant_seq_) return;  // answers a grant we did not send (a stale cell)
  last_tick_seq_ = c.sequence;
  if (finished_) return;
  const Grant g = executive_.step(c.utime, c.step_utime);
  publish_results(executive_.now());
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
  if (!decode(data, size, s)) return;
  RobotState r;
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
  r.overload = s.overload;
  r.moving = s.moving;
  r.num_held = s.num_held;
  r.first_held = s.num_held > 0 ? s.held_part_ids[0] : -1;
  cycle_.on_status(r);
  if (r.done && r.command_id > 0 && r.command_id != last_done_traced_) {
    // One ArmDone per command, at the time it finished (the status repeats at every TICK).
    last_done_traced_ = r.command_id;
    trace_.add(r.done_utime, TaskId::Arm, EventKind::ArmDone, cycle_.current_bin(), r.stop_reason);
  }
}

void Controller::on_image(const std::uint8_t* data, std::size_t size) {
  holdsite::image_t im{};
  if (!decode(data, size, im)) return;
  if (im.size != static_cast<std::int32_t>(im.data.size()) || static_cast<std::int64_t>(im.width) * im.height != im.size) {
    error_ = "image on camera " + std::string(im.bin ? "B" : "A") + ": size " + std::to_string(im.size) + " != width x height";
    return;
  }
  if (im.kind == holdsite::image_t::KIND_CALIBRATION) {
    cycle_.on_calibration_image(im.bin, im.calibration_z, im.data.data(), im.width, im.height, im.utime);
    trace_.add(im.utime, TaskId::Executive, EventKind::ImageArrived, im.bin, -1);
    return;
  }
  if (!vision_.submit(im.bin, im.image_index, im.utime, im.data.data(), im.width, im.height)) {
    error_ = vision_.error();
    return;
  }
  cycle_.on_bin_image(im.bin, im.utime);
  trace_.add(im.utime, TaskId::Executive, EventKind::ImageArrived, im.bin, im.image_index);
}

void Controller::publish_results(std::int64_t now) {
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
    l.analysis_seconds = static_cast<double>(r.cost_utime) * 1e-6;
    l.inhibited_sites = r.inhibited;
    l.num_holdsites = static_cast<std::int16_t>(r.count);
    const CameraModel& cam = cycle_.camera(b);
    for (int i = 0; i < r.count; ++i) {
      const Holdsite& h = r.holdsites[i];
      holdsite::holdsite_t t{};
      t.rank = static_cast<std::int16_t>(h.rank);
      t.x_px = h.cx;
      t.y_px = h.cy;
      t.angle_rad = h.angle_deg * kPi / 180.0;
      t.magnitude = h.magnitude;
      t.ambiguous = h.ambiguous;
      if (cam.valid()) {
        t.wrist_rad = cycle_.wrist_for(b, h);
        auto los = cam.line_of_sight(h.cx, h.cy);
        for (int k = 0; k < 3; ++k) t.los_point[k] = los.point[static_cast<std::size_t>(k)], t.los_direction[k] = los.direction[static_cast<std::size_t>(k)];
      }
      l.holdsites.push_back(t);
    }
    transport_.publish(channel::kVision[b], l);
  }
  const CycleStats& s = cycle_.stats();
  const bool over = s.finished || !s.failure.empty();
  if (s.image_cycles != published_cycles_ || (over && !final_stats_published_)) {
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
    m.vision_overruns = s.overruns;
    m.arm_seconds = static_cast<double>(s.arm_utime) * 1e-6;
    m.vision_seconds = vision_seconds();
    const double t = s.start_utime >= 0 ? static_cast<double>((s.finished ? s.end_utime : now) - s.start_utime) * 1e-6 : 0.0;
    m.session_seconds = t;
    m.seconds_per_piece = s.parts_removed ? t / s.parts_removed : 0.0;
    m.bin_empty[0] = s.bin_empty[0];
    m.bin_empty[1] = s.bin_empty[1];
    m.finished = s.finished || !s.failure.empty();
    m.failure = s.failure;
    transport_.publish(channel::kStats, m);
  }
}

}  // namespace holdsite
