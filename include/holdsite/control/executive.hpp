// The small cooperative executive: two tasks, arm and vision, on the simulated clock.
//
// Modelled on the original real-time executive, and like the embedded schedulers it follows it
// knows its tasks only as tasks (ArmTask, SliceTask): the vision task is in vision_task.hpp.
// The arm task has priority: whenever it is
// ready (the robot finished a command, the holdsites it waits for are there) it runs, and it
// runs to its next wait without consuming simulated time (issuing commands is instantaneous).
// The vision task runs only while the arm task waits, one bounded slice at a time (one output
// row of the PJ filter and its peak scan, one peak's angle, one holdsite's refinement:
// Detector::step()), and each slice is charged on the simulated clock by a CPU model. A slice
// that costs more than ExecutiveConfig::max_slice_utime is charged in quanta of at most that,
// with its results invisible until the whole cost is paid: on the clock, a task that yields
// every so many operations. The executive re-checks the arm after every slice or quantum, so
// the arm is dispatched at most one of them (plus one cell time step, the clock's quantum)
// after it became ready. The trace records every dispatch and every charge.
//
// Lockstep: the cell owns the clock. step(tick) is called with each TICK; it runs the tasks
// until the arm waits and the vision either has no work (then it grants the cell an advance
// that stops at the next event) or has consumed CPU time past the cell's clock (then it grants
// an advance exactly that far). Given the same messages, it makes the same decisions: runs are
// deterministic unless the CPU model is Measured.
//
// No allocation after construction except the trace (reserved up front; overflow is counted).
#pragma once

#include <cstdint>
#include <utility>
#include <vector>

namespace holdsite {

enum class TaskId : std::uint8_t { Executive = 0, Arm = 1, Vision = 2 };

enum class EventKind : std::uint8_t {
  ArmDispatch = 0,   // the arm task ran; value: µs it waited since it became ready
  ArmCommand = 1,    // a robot command went out; value: arm_command_t kind
  ArmDone = 2,       // the robot reported the command finished; value: stop reason
  ImageRequest = 3,  // a frame was requested; value: request id
  ImageArrived = 4,  // a frame arrived; value: image index
  VisionStart = 5,   // analysis of a frame began; value: image index
  VisionSlice = 6,   // one slice, or one quantum of a slice, was charged; value: µs of simulated time
  VisionDone = 7,    // analysis finished; value: holdsites found (0: bin empty)
  Overrun = 8,       // the arm needed holdsites that were not ready; value: image index awaited
  Attempt = 9,       // a grasp attempt began; value: attempt 1..3
  GraspResult = 10,  // a grasp attempt was decided; value: grasp_result_t outcome
  BinEmpty = 11,     // a bin was declared empty; value: image index
  Finished = 12,     // both bins empty: the session is over
  Grant = 13,        // time granted to the cell; value: µs granted (until − now)
  Calibrated = 14,   // a bin's camera model was fitted; value: RMS residual, µm
};

const char* to_string(TaskId t);
const char* to_string(EventKind k);

struct TraceEvent {
  std::int64_t utime = 0;  // µs of simulated time
  TaskId task = TaskId::Executive;
  EventKind kind = EventKind::Grant;
  std::int8_t bin = -1;    // 0 = A, 1 = B, -1 none
  std::int64_t value = 0;  // see EventKind
};

class Trace {
 public:
  explicit Trace(std::size_t capacity = 1u << 20) { events_.reserve(capacity); }
  void add(std::int64_t utime, TaskId task, EventKind kind, int bin = -1, std::int64_t value = 0) {
    if (events_.size() < events_.capacity())
      events_.push_back({utime, task, kind, static_cast<std::int8_t>(bin), value});
    else
      ++dropped_;
  }
  const std::vector<TraceEvent>& events() const { return events_; }
  std::uint64_t dropped() const { return dropped_; }
  void clear() { events_.clear(), dropped_ = 0; }

 private:
  std::vector<TraceEvent> events_;
  std::uint64_t dropped_ = 0;
};

// What the arm task waits for.
enum class Wait : std::uint8_t { None = 0, Robot = 1, Vision = 2, Image = 3, Finished = 4 };

// The arm task as the executive sees it.
class ArmTask {
 public:
  virtual ~ArmTask() = default;
  // Is it ready at `now`, and since when (µs)?
  virtual bool ready(std::int64_t now, std::int64_t* since) const = 0;
  // Runs it at `now` to its next wait.
  virtual void run(std::int64_t now) = 0;
  virtual Wait waiting() const = 0;
  // µs by which the current wait must end (a robot command's timeout); the executive never
  // grants an idle advance past it.
  virtual std::int64_t deadline() const = 0;

  // "Wants a frame": the task asked the cell for a camera frame (or one was asked again on its
  // behalf) since the executive last granted. With the slice task idle, the next grant is then a
  // zero advance, so the frame arrives and its analysis starts at once rather than after an
  // idle advance to the next robot event.
  void want_frame() { wants_frame_ = true; }
  bool wants_frame() const { return wants_frame_; }
  // Read and clear (the executive, once per grant decision).
  bool take_wants_frame() { return std::exchange(wants_frame_, false); }

 private:
  bool wants_frame_ = false;
};

// The background task as the executive sees it: work done in bounded slices, each charged on the
// simulated clock, while the arm task waits (the vision task).
class SliceTask {
 public:
  virtual ~SliceTask() = default;
  virtual bool has_work() const = 0;
  // Runs at `now` for at most `max_cost` µs of simulated time (0: no bound); returns the µs
  // charged (>= 0).
  virtual std::int64_t run_slice(std::int64_t now, std::int64_t max_cost) = 0;
};

// [executive] (the keys, in seconds: the key table in src/control/config.cpp).
struct ExecutiveConfig {
  std::int64_t idle_grant_utime = 10'000'000;  // µs
  // µs. Bounds the arm's dispatch wait under a slow CPU model (an LSI-2 image row costs about 70 ms).
  std::int64_t max_slice_utime = 10'000;
  void validate() const;  // throws ConfigError naming the key
};

struct Grant {
  std::int64_t until_utime = 0;
  bool stop_on_event = true;
  bool finished = false;  // the arm task has finished: no more grants
};

class Executive {
 public:
  Executive(ArmTask& arm, SliceTask& background, Trace& trace, const ExecutiveConfig& config = {});
  // One TICK of the cell: now = tick_utime, the cell's step is step_utime.
  Grant step(std::int64_t tick_utime, std::int64_t step_utime);
  std::int64_t now() const { return now_; }
  std::int64_t max_arm_wait_utime() const { return max_wait_; }
  std::int64_t dispatches() const { return dispatches_; }

 private:
  ArmTask& arm_;
  SliceTask& background_;
  Trace& trace_;
  ExecutiveConfig config_;
  std::int64_t now_ = 0;
  std::int64_t max_wait_ = 0;
  std::int64_t dispatches_ = 0;
};

}  // namespace holdsite
