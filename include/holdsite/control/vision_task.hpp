// The vision task: the proposer (the PJ Detector, the cup's or a baseline) and the optional rescoring
// stage run in bounded slices under the executive (executive.hpp), each slice charged on the
// simulated clock by a CPU model; one failure memory per bin.
#pragma once

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "holdsite/camera_kind.hpp"
#include "holdsite/control/executive.hpp"
#include "holdsite/control/external_vision.hpp"
#include "holdsite/vision/detector.hpp"
#include "holdsite/vision/failure_memory.hpp"
#include "holdsite/vision/proposer.hpp"
#include "holdsite/vision/rescore.hpp"

namespace holdsite {

// How vision work is charged on the simulated clock.
enum class CpuModel : std::uint8_t {
  Ops = 0,       // operations the detector executed × ns_per_op (deterministic; the default)
  Measured = 1,  // this process's measured CPU time of each slice × measured_scale (runs may differ)
  Lsi2 = 2,      // operations × a per-operation time calibrated so that the reference 128×128
                 // frame costs lsi2_frame_seconds (the paper's minicomputer: about 5 s)
};

const char* to_string(CpuModel m);  // "ops", "measured", "lsi2"
CpuModel cpu_model_from_string(const std::string& name);  // throws ConfigError naming the choices

// [cpu] (the keys: the key table in src/control/config.cpp).
struct CpuConfig {
  CpuModel model = CpuModel::Ops;
  double ns_per_op = 1.0;
  double measured_scale = 1.0;
  double lsi2_frame_seconds = 5.0;  // the paper's minicomputer: about 5 s a frame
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
class VisionTask final : public SliceTask {
 public:
  static constexpr int kMaxHoldsites = 16;
  // µs: the most one slice is charged (a minute), so that no CPU model can put an unbounded
  // stretch of simulated time between two checks of the arm and the session's cap.
  static constexpr std::int64_t kMaxSliceChargeUtime = 60'000'000;
  // The rescoring score of a jaw candidate that looks more like a part the jaws cannot close on
  // than like any they hold ([rescore] veto_wide): below any NCC less the footprints' mark-down, so
  // such candidates rank after every other, and the cycle gives one to the jaws only as a last
  // resort, after an image where neither tool had a site (Cycle::next_site).
  static constexpr double kVetoedScore = -10.0;

  struct Result {
    bool ready = false;        // analysis of the newest submitted frame is finished
    bool empty = false;        // the frame shows no parts: no holdsite, and the proposer saw none (Proposer::sees_parts)
    bool sees_parts = false;   // the proposer saw parts, proposed or not
    int image_index = -1;
    std::int64_t image_utime = 0;
    std::int64_t done_utime = 0;    // µs when it finished
    std::int64_t cost_utime = 0;    // µs of simulated time charged
    std::uint64_t ops = 0;
    std::uint64_t rescore_ops = 0;  // of ops: the rescoring stage's
    bool rescored = false;          // the holdsites are in the order of the bin's filters' scores
    int slices = 0;
    int inhibited = 0;         // failure-memory sites active during the analysis
    int count = 0;
    Holdsite holdsites[kMaxHoldsites];
  };

  // `method`: the Detector, the cup's proposer or a baseline (make_proposer), seeded with `seed`;
  // the CPU model charges whichever runs by its own operation count.
  // `rescore` (when enabled, and the method is not the cup's): the proposer keeps rescore.candidates sites, then one slice per
  // candidate scores it with the filter (rescore.hpp) and the result is re-ranked by score; the
  // arm takes them in that order. Its operations are charged like the proposer's.
  VisionTask(const DetectorConfig& detector, const FailureMemoryConfig& memory, const CpuConfig& cpu, int width,
             int height, Trace& trace, ProposerMethod method = ProposerMethod::Pj, std::uint64_t seed = 1,
             const RescoreConfig& rescore = RescoreConfig{}, CameraKind camera = CameraKind::Intensity, bool both_tools = false);

  // Copies the frame; a frame of the wrong size is refused (returns false; error() says why).
  // An intensity camera's frames are 8-bit gray; a depth camera's are height counts (depth.hpp:
  // higher = closer, every pixel valid), read by the PJ filter in mm ([detector] depth_mm_per_count).
  bool submit(int bin, int image_index, std::int64_t image_utime, const std::uint8_t* data, int width, int height);
  bool submit(int bin, int image_index, std::int64_t image_utime, const std::uint16_t* heights, int width, int height);
  CameraKind camera() const { return camera_; }
  bool has_work() const override { return running_ >= 0 || startable(0) || startable(1); }
  // Runs vision at `now` for at most `max_cost` µs of simulated time (0: no bound) and returns
  // the µs charged (>= 0). A call computes the next slice (Detector::step(), or one rescoring
  // candidate) when the previous one is paid for, and charges its cost; a slice costing more
  // than max_cost is charged over several calls, and the frame's result (ready, done_utime,
  // VisionDone) appears only when its last slice is paid.
  std::int64_t run_slice(std::int64_t now, std::int64_t max_cost = 0) override;

  const Result& result(int bin) const { return results_[bin]; }
  // Both tools ([arm] hand = "both", `both_tools`): after the jaws' proposer (and its rescoring)
  // the cup's filter runs on the same frame, in slices of its own, with its own failure memory,
  // so that the frame's result (ready, done_utime) comes when both lists are there.
  bool both_tools() const { return cup_ != nullptr; }
  const Result& cup_result(int bin) const { return cup_results_[bin]; }
  // µs of the slice in progress not yet charged (0 between slices).
  std::int64_t debt_utime() const { return debt_; }
  // True while a frame of `bin` is pending or being analysed.
  bool busy_with(int bin) const { return pending_[bin] || running_ == bin; }
  // The arm will need this bin's holdsites next: analysed first when both bins have a frame pending.
  void needed_next(int bin) { next_ = bin; }
  // A grasp aimed at (x, y) of `bin`'s image failed (or the site lay outside the bin): the
  // failure memory inhibits it in the next analyses of that bin.
  // `tool` 1 (both tools): the cup's memory. Each tool has its own: a site the jaws found no gap
  // at may be the cup's best flat patch, and a rod's shaft the cup cannot seal on the jaws' best.
  void report_failure(int bin, int x, int y, int tool = 0) { (tool == 1 && cup_ ? cup_memory_ : memory_)[bin].record_failure(x, y); }
  const FailureMemory& memory(int bin) const { return memory_[bin]; }
  const FailureMemory& cup_memory(int bin) const { return cup_memory_[bin]; }
  // A checkpoint's memory restored, or a bin's memory cleared for a new load.
  FailureMemory& memory_for_restore(int bin) { return memory_[bin]; }
  FailureMemory& cup_memory_for_restore(int bin) { return cup_memory_[bin]; }
  // Vision time charged before this process (a resumed session's): part of total_utime().
  void add_prior_utime(std::int64_t u) { total_ += u; }
  // [vision] source = "external": each frame's sites come from `external` (owned by the caller)
  // instead of the proposer; a pending frame starts only once its answer is there (so there is no
  // work while it is awaited), and its one slice is charged the node's measured time. The
  // rescoring stage does not run on its sites: the node's ranking is its own.
  void use_external(ExternalVision* external);
  bool external() const { return external_ != nullptr; }
  const Detector& detector() const { return detector_; }
  // The filters `bin`'s candidates are scored by (a candidate's score is the best of them);
  // empty while none is installed: with [rescore] filter = "designed" they are installed once
  // the bin's camera is calibrated (install_designed_filters, designed.hpp), before its first frame.
  const std::vector<Rescorer>& rescorers(int bin) const { return rescorers_[bin]; }
  // What each of them is: the part it was designed for and the scale it was designed at.
  struct FilterInfo {
    std::string part;       // "" for a filter file's without one
    double m_per_px = 0.0;  // 0 for a filter file's
    bool veto = false;      // a part the jaws cannot close on ([rescore] veto_wide): a candidate most like it ranks last
  };
  const std::vector<FilterInfo>& rescorer_info(int bin) const { return rescorer_info_[bin]; }
  // Replaces `bin`'s filters (start-up only: not allocation-free). At most kMaxRescoreFilters, one
  // info each; refused (false, error() says why) while a frame of that bin is being analysed.
  bool set_rescorers(int bin, std::vector<Rescorer> filters, std::vector<FilterInfo> info);
  // `bin`'s finger footprints for the detector's clearance ranking
  // (Detector::set_footprint; install_finger_footprint, designed.hpp), set once its camera is
  // calibrated; each of the bin's frames is ranked with them, and the rescoring stage keeps a
  // candidate they block after every clear one too. Refused (false, error() says why) for a bad
  // footprint or while a frame of that bin is being analysed.
  bool set_footprint(int bin, const FingerFootprint& footprint);
  const FingerFootprint& footprint(int bin) const { return footprint_[bin]; }
  double ns_per_op() const { return ns_per_op_; }
  std::int64_t max_slice_utime() const { return max_slice_; }
  std::int64_t total_utime() const { return total_; }
  const std::string& error() const { return error_; }
  int width() const { return width_; }
  int height() const { return height_; }

 private:
  bool compute_slice(std::int64_t now);  // the next slice's work; sets debt_, finishing_
  bool startable(int bin) const { return pending_[bin] && (external_ == nullptr || external_->answered(bin)); }
  bool submit_bytes(int bin, int image_index, std::int64_t image_utime, const void* data, int width, int height, CameraKind kind);
  CameraKind camera_;
  Detector detector_;
  std::unique_ptr<Proposer> baseline_;  // set when the method is not the PJ detector (a baseline, the cup's)
  Proposer* active_;                    // detector_, *baseline_ or *external_
  ExternalVision* external_ = nullptr;
  bool rescoring_;                      // [rescore] filter is not "none"
  std::vector<Rescorer> rescorers_[2];  // per bin; a file's filter goes to both
  std::vector<FilterInfo> rescorer_info_[2];
  // Each bin's filters check the jaws themselves (a depth camera's jaw check): set with the filters.
  bool jaw_checked_[2] = {false, false};
  static bool checks_jaws(const std::vector<Rescorer>& filters);
  FingerFootprint footprint_[2];
  int rescore_next_ = -1;               // candidate the next slice scores; -1: proposer stage
  FailureMemory memory_[2];
  std::unique_ptr<Proposer> cup_;       // both tools: the cup's filter, after the jaws'
  FailureMemory cup_memory_[2];
  Result cup_results_[2];
  bool cup_stage_ = false;              // the frame's slices are the cup's now
  std::uint64_t cup_ops_before_ = 0;
  CpuConfig cpu_;
  double ns_per_op_;
  int width_, height_;
  Trace& trace_;
  std::vector<std::uint8_t> frames_[2];  // pending frame per bin (two bytes a pixel from a depth camera)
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

}  // namespace holdsite
