// The small cooperative executive: two tasks, arm and vision, on the simulated clock.
//
// Modelled on the original real-time executive. The arm task has priority: whenever it is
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
#include <memory>
#include <string>
#include <vector>

#include "holdsite/baselines.hpp"
#include "holdsite/detector.hpp"
#include "holdsite/failure_memory.hpp"
#include "holdsite/rescore.hpp"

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

// How vision work is charged on the simulated clock.
enum class CpuModel : std::uint8_t {
  Ops = 0,       // operations the detector executed × ns_per_op (deterministic; the default)
  Measured = 1,  // this process's measured CPU time of each slice × measured_scale (runs may differ)
  Lsi2 = 2,      // operations × a per-operation time calibrated so that the reference 128×128
                 // frame costs lsi2_frame_seconds (the paper's minicomputer: about 5 s)
};

struct CpuConfig {
  CpuModel model = CpuModel::Ops;
  double ns_per_op = 1.0;            // Ops: ns of simulated time per operation (0: vision is free)
  double measured_scale = 1.0;       // Measured: simulated s per measured CPU s
  double lsi2_frame_seconds = 5.0;   // Lsi2: cost of the reference frame, s
  void validate() const;
};

// Operations of the default detector on the LSI-2 reference frame: a 128×128 picture of
// seeded bright bars on a darker floor with noise, the look of a bin of connecting rods
// (reference_frame()). Computed, not assumed.
std::uint64_t lsi2_reference_ops(const DetectorConfig& config);
std::vector<std::uint8_t> reference_frame(int width = 128, int height = 128, std::uint32_t seed = 1);

// Per-operation time in ns that the CPU model charges (Measured: 0, it measures instead).
double cpu_ns_per_op(const CpuConfig& cpu, const DetectorConfig& detector);

// The vision task: one resumable Detector shared by both bins (same camera size), one failure
// memory per bin, at most one pending frame per bin (a newer frame replaces an unanalysed one).
class VisionTask {
 public:
  static constexpr int kMaxHoldsites = 16;

  struct Result {
    bool ready = false;        // analysis of the newest submitted frame is finished
    bool empty = false;        // no uninhibited peak reached T
    int image_index = -1;
    std::int64_t image_utime = 0;
    std::int64_t done_utime = 0;    // µs when it finished
    std::int64_t cost_utime = 0;    // µs of simulated time charged
    std::uint64_t ops = 0;
    std::uint64_t rescore_ops = 0;  // of ops: the rescoring stage's
    int slices = 0;
    int inhibited = 0;         // failure-memory sites active during the analysis
    int count = 0;
    Holdsite holdsites[kMaxHoldsites];
  };

  // `method`: "pj" (the Detector) or a baseline of baselines.hpp ("blind", "brightest"), seeded
  // with `seed`; the CPU model charges whichever runs by its own operation count.
  // `rescore` (when enabled): the proposer keeps rescore.candidates sites, then one slice per
  // candidate scores it with the filter (rescore.hpp) and the result is re-ranked by score; the
  // arm takes them in that order. Its operations are charged like the proposer's.
  VisionTask(const DetectorConfig& detector, const FailureMemoryConfig& memory, const CpuConfig& cpu, int width,
             int height, Trace& trace, const std::string& method = "pj", std::uint64_t seed = 1,
             const RescoreConfig& rescore = RescoreConfig{});

  // Copies the frame; a frame of the wrong size is refused (returns false; error() says why).
  bool submit(int bin, int image_index, std::int64_t image_utime, const std::uint8_t* data, int width, int height);
  bool has_work() const { return running_ >= 0 || pending_[0] || pending_[1]; }
  // Runs vision at `now` for at most `max_cost` µs of simulated time (0: no bound) and returns
  // the µs charged (>= 0). A call computes the next slice (Detector::step(), or one rescoring
  // candidate) when the previous one is paid for, and charges its cost; a slice costing more
  // than max_cost is charged over several calls, and the frame's result (ready, done_utime,
  // VisionDone) appears only when its last slice is paid.
  std::int64_t run_slice(std::int64_t now, std::int64_t max_cost = 0);

  const Result& result(int bin) const { return results_[bin]; }
  // µs of the slice in progress not yet charged (0 between slices).
  std::int64_t debt_utime() const { return debt_; }
  // True while a frame of `bin` is pending or being analysed.
  bool busy_with(int bin) const { return pending_[bin] || running_ == bin; }
  // The bin to analyse first when both have a pending frame (the one the arm needs next).
  void prefer(int bin) { next_ = bin; }
  FailureMemory& memory(int bin) { return memory_[bin]; }
  const Detector& detector() const { return detector_; }
  const Rescorer& rescorer() const { return rescorer_; }
  double ns_per_op() const { return ns_per_op_; }
  std::int64_t max_slice_utime() const { return max_slice_; }
  std::int64_t total_utime() const { return total_; }
  const std::string& error() const { return error_; }
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  bool compute_slice(std::int64_t now);  // the next slice's work; sets debt_, finishing_
  Detector detector_;
  std::unique_ptr<Proposer> baseline_;  // set when the method is not "pj"
  Proposer* active_;                    // detector_ or *baseline_
  Rescorer rescorer_;                   // disabled unless [rescore] filter is set
  int rescore_next_ = -1;               // candidate the next slice scores; -1: proposer stage
  FailureMemory memory_[2];
  CpuConfig cpu_;
  double ns_per_op_;
  int width_, height_;
  Trace& trace_;
  std::vector<std::uint8_t> frames_[2];  // pending frame per bin
  std::vector<std::uint8_t> work_;       // frame being analysed
  bool pending_[2] = {false, false};
  int pending_index_[2] = {-1, -1};
  std::int64_t pending_utime_[2] = {0, 0};
  int running_ = -1;                     // bin being analysed, -1 none
  int next_ = 0;                         // bin to prefer when both are pending
  std::uint64_t ops_before_ = 0;
  double carry_ns_ = 0;                  // sub-µs remainder of the cost, carried to the next slice
  std::int64_t debt_ = 0;                // µs of the computed slice not yet charged on the clock
  bool finishing_ = false;               // the computed slice is the frame's last
  std::int64_t max_slice_ = 0, total_ = 0;
  Result results_[2];
  std::string error_;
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
};

struct ExecutiveConfig {
  std::int64_t idle_grant_utime = 10'000'000;  // µs: advance granted when nothing runs (stops at the next event)
  // µs: the most of a vision slice charged before the arm is re-checked (0: whole slices). Bounds
  // the arm's dispatch wait under a slow CPU model (an LSI-2 image row costs about 70 ms).
  std::int64_t max_slice_utime = 10'000;
};

struct Grant {
  std::int64_t until_utime = 0;
  bool stop_on_event = true;
  bool finished = false;  // the arm task has finished: no more grants
};

class Executive {
 public:
  Executive(ArmTask& arm, VisionTask& vision, Trace& trace, const ExecutiveConfig& config = {});
  // One TICK of the cell: now = tick_utime, the cell's step is step_utime.
  Grant step(std::int64_t tick_utime, std::int64_t step_utime);
  // A camera frame was requested (the controller's port calls this): if the vision is idle at
  // the next grant, that grant is a zero advance, so the frame is analysed as soon as it is here.
  void frame_requested() { frame_requested_ = true; }
  std::int64_t now() const { return now_; }
  std::int64_t max_arm_wait_utime() const { return max_wait_; }
  std::int64_t dispatches() const { return dispatches_; }

 private:
  ArmTask& arm_;
  VisionTask& vision_;
  Trace& trace_;
  ExecutiveConfig config_;
  std::int64_t now_ = 0;
  std::int64_t max_wait_ = 0;
  std::int64_t dispatches_ = 0;
  bool frame_requested_ = false;
};

}  // namespace holdsite
