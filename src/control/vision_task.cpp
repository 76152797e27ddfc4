#include "holdsite/control/vision_task.hpp"

#include <time.h>

#include <algorithm>
#include <limits>
#include <cmath>
#include <cstring>

#include "holdsite/error.hpp"
#include "holdsite/units.hpp"

namespace holdsite {

const char* to_string(CpuModel m) { return m == CpuModel::Ops ? "ops" : m == CpuModel::Measured ? "measured" : "lsi2"; }

CpuModel cpu_model_from_string(const std::string& name) {
  if (name == "ops") return CpuModel::Ops;
  if (name == "measured") return CpuModel::Measured;
  if (name == "lsi2") return CpuModel::Lsi2;
  throw ConfigError("cpu.model must be \"ops\", \"measured\" or \"lsi2\", got \"" + name + "\"");
}

void CpuConfig::validate() const {
  if (!(ns_per_op >= 0) || !std::isfinite(ns_per_op)) throw ConfigError("cpu: ns_per_op must be >= 0");
  if (!(measured_scale >= 0) || !std::isfinite(measured_scale)) throw ConfigError("cpu: measured_scale must be >= 0");
  if (!(lsi2_frame_seconds > 0) || !std::isfinite(lsi2_frame_seconds)) throw ConfigError("cpu: lsi2_frame_seconds must be > 0");
}

std::vector<std::uint8_t> reference_frame(int width, int height, std::uint32_t seed) {
  std::uint32_t s = seed * 2654435761u + 12345u;
  auto rnd = [&s]() {  // xorshift32: the same numbers on every platform
    s ^= s << 13;
    s ^= s >> 17;
    s ^= s << 5;
    return static_cast<double>(s) / 4294967296.0;
  };
  std::vector<double> img(static_cast<std::size_t>(width) * height, 60.0);
  for (int bar = 0; bar < 20; ++bar) {
    const double cx = rnd() * width, cy = rnd() * height, a = rnd() * kPi, len = 28, half_w = 3.5;
    const double ca = std::cos(a), sa = std::sin(a), level = 150 + 60 * rnd();
    for (int y = 0; y < height; ++y)
      for (int x = 0; x < width; ++x) {
        const double dx = x - cx, dy = y - cy, along = dx * ca + dy * sa, across = -dx * sa + dy * ca;
        if (std::abs(along) <= len / 2 && std::abs(across) <= half_w) img[static_cast<std::size_t>(y) * width + x] = level;
      }
  }
  std::vector<std::uint8_t> out(img.size());
  for (std::size_t i = 0; i < img.size(); ++i) out[i] = static_cast<std::uint8_t>(std::clamp(img[i] + 16 * (rnd() - 0.5), 0.0, 255.0));
  return out;
}

std::uint64_t lsi2_reference_ops(const DetectorConfig& config) {
  auto frame = reference_frame();
  Detector d(config, 128, 128);
  d.detect(Gray8View(frame.data(), 128, 128));
  return d.ops();
}

double cpu_ns_per_op(const CpuConfig& cpu, const DetectorConfig& detector) {
  switch (cpu.model) {
    case CpuModel::Ops: return cpu.ns_per_op;
    case CpuModel::Measured: return 0.0;
    case CpuModel::Lsi2: return cpu.lsi2_frame_seconds * 1e9 / static_cast<double>(lsi2_reference_ops(detector));
  }
  return cpu.ns_per_op;
}

namespace {
double thread_cpu_ns() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) * 1e9 + static_cast<double>(ts.tv_nsec);
}
}  // namespace

namespace {
// The rescoring filters re-rank jaw holdsites: the cup's sites keep the cup filter's order.
bool rescores(const RescoreConfig& rescore, ProposerMethod method) { return rescore.enabled() && method != ProposerMethod::Cup; }

// While rescoring, the proposer keeps as many sites as the rescoring stage re-ranks.
DetectorConfig proposer_config(const DetectorConfig& detector, const RescoreConfig& rescore, ProposerMethod method) {
  DetectorConfig c = detector;
  if (rescores(rescore, method)) {
    rescore.validate();
    c.S = rescore.candidates;
  }
  return c;
}

std::vector<Rescorer> file_rescorers(const RescoreConfig& rescore, ProposerMethod method) {
  if (!rescores(rescore, method) || rescore.designed()) return {};
  return {Rescorer(rescore.file.templ, rescore.file.rows, rescore.file.cols, rescore.score.value_or(rescore.file.score))};
}
}  // namespace

VisionTask::VisionTask(const DetectorConfig& detector_in, const FailureMemoryConfig& memory, const CpuConfig& cpu,
                       int width, int height, Trace& trace, ProposerMethod method, std::uint64_t seed,
                       const RescoreConfig& rescore, CameraKind camera, bool both_tools)
    : detector_(proposer_config(detector_in, rescore, method), width, height, camera == CameraKind::Depth ? 65535u : 255u),
      // The detector is always there (its configuration, the LSI-2 calibration); a baseline runs instead of it.
      baseline_(method == ProposerMethod::Pj ? nullptr : make_proposer(method, detector_.config(), width, height, seed)),
      active_(baseline_ ? baseline_.get() : &detector_),
      rescoring_(rescores(rescore, method)),
      rescorers_{file_rescorers(rescore, method), file_rescorers(rescore, method)},
      rescorer_info_{std::vector<FilterInfo>(rescorers_[0].size(), FilterInfo{rescore.file.part, 0.0}),
                     std::vector<FilterInfo>(rescorers_[1].size(), FilterInfo{rescore.file.part, 0.0})},
      memory_{FailureMemory(memory), FailureMemory(memory)},
      cup_(both_tools ? make_proposer(ProposerMethod::Cup, detector_in, width, height, seed) : nullptr),
      cup_memory_{FailureMemory(memory), FailureMemory(memory)},
      cpu_(cpu),
      ns_per_op_((cpu.validate(), cpu_ns_per_op(cpu, detector_in))),
      width_(width),
      height_(height),
      trace_(trace) {
  for (int b = 0; b < 2; ++b) jaw_checked_[b] = checks_jaws(rescorers_[b]);
  // Checked here too (ControllerConfig::validate says it with the keys' names): the baselines
  // and a filter file read 8-bit gray; the designed filters are designed for the camera's kind.
  if (camera == CameraKind::Depth && (baseline_ || cup_ || (rescoring_ && !rescore.designed())))
    throw ConfigError("a depth camera's frames are read by the PJ filter and the designed rescoring filters only (no baseline "
                      "or cup method, no filter file)");
  camera_ = camera;
  const std::size_t bytes = static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * (camera == CameraKind::Depth ? 2 : 1);
  for (auto& f : frames_) f.resize(bytes);
  work_.resize(bytes);
}

bool VisionTask::set_rescorers(int bin, std::vector<Rescorer> filters, std::vector<FilterInfo> info) {
  if (bin < 0 || bin > 1) {
    error_ = "rescoring filters for bin " + std::to_string(bin) + " (expected 0 = A or 1 = B)";
    return false;
  }
  if (running_ == bin) {
    error_ = "rescoring filters of bin " + std::string(bin ? "B" : "A") + " replaced while its frame is analysed";
    return false;
  }
  if (filters.size() > kMaxRescoreFilters || info.size() != filters.size()) {
    error_ = "rescoring filters of bin " + std::string(bin ? "B" : "A") + ": " + std::to_string(filters.size()) +
             " filters (at most " + std::to_string(kMaxRescoreFilters) + ", one name each)";
    return false;
  }
  rescorers_[bin] = std::move(filters);
  rescorer_info_[bin] = std::move(info);
  jaw_checked_[bin] = checks_jaws(rescorers_[bin]);
  return true;
}

bool VisionTask::checks_jaws(const std::vector<Rescorer>& filters) {
  for (const Rescorer& f : filters)
    if (f.jaw_min_clearance() > 0) return true;
  return false;
}

bool VisionTask::set_footprint(int bin, const FingerFootprint& footprint) {
  if (bin < 0 || bin > 1) {
    error_ = "finger footprints for bin " + std::to_string(bin) + " (expected 0 = A or 1 = B)";
    return false;
  }
  if (running_ >= 0) {
    error_ = "finger footprints of bin " + std::string(bin ? "B" : "A") + " set while a frame is analysed";
    return false;
  }
  try {
    detector_.set_footprint(footprint);  // checked here, so the frame's begin cannot fail on it
  } catch (const ConfigError& e) {
    error_ = "finger footprints of bin " + std::string(bin ? "B" : "A") + ": " + e.what();
    return false;
  }
  footprint_[bin] = footprint;
  return true;
}

void VisionTask::use_external(ExternalVision* external) {
  external_ = external;
  active_ = external ? external : baseline_ ? baseline_.get() : &detector_;
}

bool VisionTask::submit(int bin, int image_index, std::int64_t image_utime, const std::uint8_t* data, int width,
                        int height) {
  return submit_bytes(bin, image_index, image_utime, data, width, height, CameraKind::Intensity);
}

bool VisionTask::submit(int bin, int image_index, std::int64_t image_utime, const std::uint16_t* heights, int width,
                        int height) {
  return submit_bytes(bin, image_index, image_utime, heights, width, height, CameraKind::Depth);
}

bool VisionTask::submit_bytes(int bin, int image_index, std::int64_t image_utime, const void* data, int width, int height,
                              CameraKind kind) {
  if (kind != camera_) {
    error_ = std::string("a ") + (kind == CameraKind::Depth ? "16-bit depth" : "8-bit intensity") + " frame for a vision task configured for " +
             (camera_ == CameraKind::Depth ? "depth" : "intensity") + " frames";
    return false;
  }
  if (bin < 0 || bin > 1) {
    error_ = "frame for bin " + std::to_string(bin) + " (expected 0 = A or 1 = B)";
    return false;
  }
  if (width != width_ || height != height_ || data == nullptr) {
    error_ = "frame of bin " + std::string(bin ? "B" : "A") + " is " + std::to_string(width) + "x" + std::to_string(height) +
             ", the vision task was configured for " + std::to_string(width_) + "x" + std::to_string(height_);
    return false;
  }
  std::memcpy(frames_[bin].data(), data, frames_[bin].size());
  pending_[bin] = true;
  pending_index_[bin] = image_index;
  pending_utime_[bin] = image_utime;
  results_[bin].ready = false;
  return true;
}

std::int64_t VisionTask::run_slice(std::int64_t now, std::int64_t max_cost) {
  if (debt_ == 0 && !compute_slice(now)) return 0;
  // Pay the slice's cost on the clock, at most max_cost of it per call.
  const std::int64_t pay = max_cost > 0 ? std::min(debt_, max_cost) : debt_;
  debt_ -= pay;
  const int bin = running_;
  Result& r = results_[bin];
  max_slice_ = std::max(max_slice_, pay);
  total_ += pay;
  r.cost_utime += pay;
  trace_.add(now, TaskId::Vision, EventKind::VisionSlice, bin, pay);
  if (debt_ == 0 && finishing_) {
    finishing_ = false;
    // Empty only when the frame shows no parts: a cup's flat tops all remembered as failures, or
    // all tilted, leave a bin that is not empty (the arm task images it again: cycle.hpp).
    r.empty = r.count == 0 && !r.sees_parts;
    r.done_utime = now + pay;
    // A newer frame may have arrived meanwhile: this result is then stale but still reported.
    r.ready = !pending_[bin];
    running_ = -1;
    trace_.add(now + pay, TaskId::Vision, EventKind::VisionDone, bin, r.count);
  }
  return pay;
}

bool VisionTask::compute_slice(std::int64_t now) {
  const double t0 = cpu_.model == CpuModel::Measured ? thread_cpu_ns() : 0.0;
  std::uint64_t ops = 0;
  if (running_ < 0) {
    // Start the frame: prefer the bin not analysed last, so neither bin starves.
    int bin = startable(next_) ? next_ : 1 - next_;
    if (!startable(bin)) return false;
    next_ = 1 - bin;
    running_ = bin;
    pending_[bin] = false;
    work_.swap(frames_[bin]);
    Result& r = results_[bin];
    r = Result{};
    r.image_index = pending_index_[bin];
    r.image_utime = pending_utime_[bin];
    r.inhibited = memory_[bin].active_count();
    if (cup_) {
      Result& c = cup_results_[bin];
      c = Result{};
      c.image_index = r.image_index;
      c.image_utime = r.image_utime;
      c.inhibited = cup_memory_[bin].active_count();
    }
    trace_.add(now, TaskId::Vision, EventKind::VisionStart, bin, r.image_index);
    if (external_ != nullptr) external_->select(bin);
    detector_.set_footprint(footprint_[bin]);  // the bin's camera's (checked by set_footprint; no allocation)
    if (camera_ == CameraKind::Depth && external_ == nullptr) {
      detector_.begin(Gray16View(reinterpret_cast<const std::uint16_t*>(work_.data()), width_, height_), &memory_[bin]);
    } else  // (an external node reads the frame off the bus, not this copy)
      active_->begin(Gray8View(work_.data(), width_, height_), &memory_[bin]);
    ops_before_ = 0;
  }
  const int bin = running_;
  Result& r = results_[bin];
  bool more;
  const bool proposer_slice = rescore_next_ < 0 && !cup_stage_;
  if (cup_stage_) {
    // The cup's filter on the same frame (both tools), charged like the jaws' by its operations.
    Result& c = cup_results_[bin];
    more = cup_->step();
    ops = cup_->ops() - cup_ops_before_;
    cup_ops_before_ = cup_->ops();
    c.ops += ops;
    c.slices += 1;
    if (!more) {
      c.count = std::min(cup_->count(), kMaxHoldsites);
      for (int i = 0; i < c.count; ++i) c.holdsites[i] = cup_->holdsite(i);
      c.sees_parts = cup_->sees_parts();
      c.empty = c.count == 0 && !c.sees_parts;  // as the cup alone decides it (run_slice)
      cup_stage_ = false;
    }
  } else if (proposer_slice) {
    more = active_->step();
    ops = active_->ops() - ops_before_;
    ops_before_ = active_->ops();
    if (!more) {
      r.count = std::min(active_->count(), kMaxHoldsites);
      r.sees_parts = active_->sees_parts();
      for (int i = 0; i < r.count; ++i) r.holdsites[i] = active_->holdsite(i);
      // An external node's ranking is its own: the rescoring stage re-ranks the built-in proposers'.
      if (rescoring_ && !rescorers_[bin].empty() && r.count > 0 && external_ == nullptr) rescore_next_ = 0, more = true;
    }
  } else {
    // One candidate per slice (all of the bin's filters), so the arm never waits longer than
    // one candidate's scores.
    Holdsite& h = r.holdsites[rescore_next_];
    // The best of the filters of parts the jaws hold, and of the wide parts' veto filters (there is
    // at least one of the first whenever there are any filters: designed_filters).
    double best = -std::numeric_limits<double>::infinity(), veto = best;
    for (std::size_t k = 0; k < rescorers_[bin].size(); ++k) {
      Rescorer& f = rescorers_[bin][k];
      const std::uint64_t before = f.ops();
      // Scored where the arm will aim: the refined centre. A mixed bin's candidate is whichever
      // part it looks most like.
      const double s = camera_ == CameraKind::Depth
                           ? f.score(Gray16View(reinterpret_cast<const std::uint16_t*>(work_.data()), width_, height_), h.cx, h.cy, h.angle_deg)
                           : f.score(Gray8View(work_.data(), width_, height_), h.cx, h.cy, h.angle_deg);
      double& m = rescorer_info_[bin][k].veto ? veto : best;
      m = std::max(m, s);
      ops += f.ops() - before;
    }
    // A candidate the finger footprints block stays after every clear one, as the detector ranked
    // it, unless the filters check the jaws themselves (a depth camera's jaw check): the same
    // cause marked down twice would rank a ring's side, which only the section check marks,
    // before a shaft with a crowded jaw (tuning seeds, docs/results.md).
    h.score = h.footprint_checked && h.finger_room < 0 && !jaw_checked_[bin] ? best - 2.0 : best;
    if (veto > best) h.score = kVetoedScore;
    r.rescore_ops += ops;
    more = ++rescore_next_ < r.count;
    if (!more) {
      Rescorer::rerank(r.holdsites, r.count);
      r.rescored = true;
      rescore_next_ = -1;
    }
  }
  if (!more && cup_ && !cup_stage_ && cup_results_[bin].slices == 0) {
    // The jaws' list is done: the cup's filter next, on the same frame, with the cup's memory.
    cup_stage_ = true;
    cup_->begin(Gray8View(work_.data(), width_, height_), &cup_memory_[bin]);
    cup_ops_before_ = 0;
    more = true;
  }
  double ns;
  if (external_ != nullptr && proposer_slice)
    ns = external_->cost_ns();  // the node's own measured time, whatever the CPU model
  else if (cpu_.model == CpuModel::Measured)
    ns = (thread_cpu_ns() - t0) * cpu_.measured_scale;
  else
    ns = static_cast<double>(ops) * ns_per_op_ + carry_ns_;
  // One slice's charge is bounded whatever the model says (the keys' ranges keep it far below):
  // the executive re-checks the arm, the session's cap and the signals between slices.
  ns = std::min(ns, static_cast<double>(kMaxSliceChargeUtime) * 1000.0);
  const std::int64_t cost = static_cast<std::int64_t>(ns / 1000.0);
  carry_ns_ = cpu_.model == CpuModel::Measured ? 0.0 : ns - static_cast<double>(cost) * 1000.0;
  r.ops += ops;
  r.slices += 1;
  debt_ = cost;
  finishing_ = !more;
  return true;
}

}  // namespace holdsite
