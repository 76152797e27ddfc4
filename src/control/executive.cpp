#include "holdsite/control/executive.hpp"

#include <algorithm>
#include <utility>

#include "holdsite/error.hpp"

namespace holdsite {

const char* to_string(TaskId t) {
  switch (t) {
    case TaskId::Executive: return "executive";
    case TaskId::Arm: return "arm";
    case TaskId::Vision: return "vision";
  }
  return "?";
}

const char* to_string(EventKind k) {
  switch (k) {
    case EventKind::ArmDispatch: return "arm_dispatch";
    case EventKind::ArmCommand: return "arm_command";
    case EventKind::ArmDone: return "arm_done";
    case EventKind::ImageRequest: return "image_request";
    case EventKind::ImageArrived: return "image_arrived";
    case EventKind::VisionStart: return "vision_start";
    case EventKind::VisionSlice: return "vision_slice";
    case EventKind::VisionDone: return "vision_done";
    case EventKind::Overrun: return "overrun";
    case EventKind::Attempt: return "attempt";
    case EventKind::GraspResult: return "grasp_result";
    case EventKind::BinEmpty: return "bin_empty";
    case EventKind::Finished: return "finished";
    case EventKind::Grant: return "grant";
    case EventKind::Calibrated: return "calibrated";
  }
  return "?";
}

void ExecutiveConfig::validate() const {
  if (idle_grant_utime <= 0) throw ConfigError("executive.idle_grant_seconds must be > 0 s");
  if (max_slice_utime < 0) throw ConfigError("executive.max_slice_seconds must be >= 0");
}

Executive::Executive(ArmTask& arm, SliceTask& background, Trace& trace, const ExecutiveConfig& config)
    : arm_(arm), background_(background), trace_(trace), config_(config) {
  config_.validate();
}

Grant Executive::step(std::int64_t tick_utime, std::int64_t step_utime) {
  now_ = std::max(now_, tick_utime);
  const std::int64_t quantum = std::max<std::int64_t>(step_utime, 1);
  for (;;) {
    std::int64_t since = now_;
    // Arm first: it has priority.
    while (arm_.waiting() != Wait::Finished && arm_.ready(now_, &since)) {
      const std::int64_t waited = std::max<std::int64_t>(0, now_ - since);
      max_wait_ = std::max(max_wait_, waited);
      ++dispatches_;
      trace_.add(now_, TaskId::Arm, EventKind::ArmDispatch, -1, waited);
      arm_.run(now_);
    }
    if (arm_.waiting() == Wait::Finished) return {now_, true, true};
    // A frame requested since the last grant is on its way (the cell serves a request before the
    // grant that follows it); with the vision idle, a zero advance lets it arrive, so that its
    // analysis starts now rather than after an idle advance to the next robot event.
    const bool frame_coming = arm_.take_wants_frame();
    if (!background_.has_work()) {
      if (arm_.waiting() != Wait::Robot || frame_coming) {
        // The arm waits for a frame the cell is sending, or the vision does: a zero advance
        // lets it arrive.
        trace_.add(now_, TaskId::Executive, EventKind::Grant, -1, 0);
        return {now_, true, false};
      }
      const std::int64_t until = std::max(now_ + 1, std::min(now_ + config_.idle_grant_utime, arm_.deadline()));
      trace_.add(now_, TaskId::Executive, EventKind::Grant, -1, until - now_);
      return {until, true, false};
    }
    // Vision slices while the arm waits, until the CPU clock passes the cell's next step.
    while (background_.has_work() && now_ < tick_utime + quantum) {
      now_ += background_.run_slice(now_, config_.max_slice_utime);
      if (arm_.ready(now_, &since)) break;  // e.g. the holdsites it waited for are done
    }
    if (now_ > tick_utime) {
      trace_.add(now_, TaskId::Executive, EventKind::Grant, -1, now_ - tick_utime);
      return {now_, false, false};
    }
    // Zero-cost slices (free vision): loop and let the arm run at the same instant.
  }
}

}  // namespace holdsite
