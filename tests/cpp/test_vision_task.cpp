// The vision task's slices and quanta (executive.hpp, detector.hpp):
// - the detector's slices are bounded: after the filter rows, one peak's angle and bands per
//   slice, then one refined holdsite per slice, none costing more than the dearest row;
// - a slice dearer than max_cost is charged in quanta of at most max_cost, its results (and the
//   frame's completion) invisible until the whole cost is paid, and the frame costs exactly what
//   it costs charged whole, with the same holdsites;
// - a bin with several designed filters (a mixed bin) scores each candidate by the best of them,
//   charges every filter's operations, and ranks by that score;
// - with the cup's proposer a bin is empty only when its frame shows no flat top at all: one whose
//   tops are all remembered failures is not (the failure memory must not empty a bin).
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <vector>

#include "check.hpp"
#include "holdsite/vision/detector.hpp"
#include "holdsite/control/vision_task.hpp"
#include "holdsite/vision/design.hpp"

namespace {

void detector_slices_are_bounded() {
  const auto frame = holdsite::reference_frame();
  holdsite::DetectorConfig cfg;  // rank = clearance, 16 candidates, S = 5
  holdsite::Detector det(cfg, 128, 128);
  CHECK(det.begin(holdsite::Gray8View(frame.data(), 128, 128)));
  std::vector<std::uint64_t> costs;
  std::uint64_t before = det.ops();
  bool more = true;
  while (more) {
    more = det.step();
    costs.push_back(det.ops() - before);
    before = det.ops();
  }
  const int rows = det.grid().height;
  const int n = static_cast<int>(costs.size());
  std::printf("detector: %d slices (%d rows), %d holdsites, %llu ops\n", n, rows, det.count(),
              static_cast<unsigned long long>(det.ops()));
  CHECK(det.count() == cfg.S);
  // Rows, then one slice per candidate peak (at least S, at most `candidates`), then S refinements.
  CHECK(n >= rows + cfg.S + det.count());
  CHECK(n <= rows + cfg.candidates + det.count());
  CHECK(det.slices() == n);
  // Past the first row (which also integrates the window's first rows), no slice costs more than
  // the dearest row: the angle stage is no longer one long slice.
  const std::uint64_t dearest_row = *std::max_element(costs.begin() + 1, costs.begin() + rows);
  const std::uint64_t dearest_late = *std::max_element(costs.begin() + rows, costs.end());
  std::printf("detector: dearest row %llu ops, dearest angle/refine slice %llu ops\n",
              static_cast<unsigned long long>(dearest_row), static_cast<unsigned long long>(dearest_late));
  CHECK(dearest_late <= dearest_row);
  // detect() runs the same slices: the same list.
  holdsite::Detector again(cfg, 128, 128);
  CHECK(again.detect(holdsite::Gray8View(frame.data(), 128, 128)) == det.count());
  for (int i = 0; i < det.count(); ++i) {
    CHECK(again.holdsite(i).x == det.holdsite(i).x && again.holdsite(i).y == det.holdsite(i).y);
    CHECK(again.holdsite(i).cx == det.holdsite(i).cx && again.holdsite(i).angle_deg == det.holdsite(i).angle_deg);
  }
}

struct Analysis {
  std::int64_t cost = 0;
  int charges = 0;
  std::int64_t max_charge = 0;
  holdsite::VisionTask::Result result;
};

// One frame of bin 0 through a VisionTask on the LSI-2 model, charged at most max_cost per call.
Analysis analyse(std::int64_t max_cost, holdsite::Trace& trace) {
  const auto frame = holdsite::reference_frame(128, 128, 7);
  holdsite::CpuConfig cpu;
  cpu.model = holdsite::CpuModel::Lsi2;
  holdsite::VisionTask task(holdsite::DetectorConfig{}, holdsite::FailureMemoryConfig{}, cpu, 128, 128, trace);
  CHECK(task.submit(0, 1, 0, frame.data(), 128, 128));
  Analysis a;
  std::int64_t now = 0;
  while (task.has_work()) {
    const std::int64_t c = task.run_slice(now, max_cost);
    now += c;
    a.cost += c;
    a.max_charge = std::max(a.max_charge, c);
    ++a.charges;
    // Nothing of the frame is visible while any of its cost is unpaid.
    if (task.has_work()) CHECK(!task.result(0).ready);
    CHECK(task.debt_utime() >= 0);
  }
  CHECK(task.debt_utime() == 0);
  a.result = task.result(0);
  CHECK(a.result.ready && a.result.done_utime == now && a.result.cost_utime == a.cost);
  return a;
}

void quanta_charge_the_same_work() {
  holdsite::Trace t_whole(1 << 16), t_quanta(1 << 16);
  const Analysis whole = analyse(0, t_whole);
  const Analysis quanta = analyse(10'000, t_quanta);
  std::printf("vision task: whole slices %d charges (largest %lld us), quanta %d charges (largest %lld us), %lld us a frame\n",
              whole.charges, static_cast<long long>(whole.max_charge), quanta.charges,
              static_cast<long long>(quanta.max_charge), static_cast<long long>(quanta.cost));
  CHECK(whole.max_charge > 10'000);  // an LSI-2 row is dearer than the quantum, so quanta are used
  CHECK(quanta.max_charge <= 10'000);
  CHECK(quanta.charges > whole.charges);
  CHECK(quanta.cost == whole.cost);
  CHECK(quanta.result.ops == whole.result.ops && quanta.result.slices == whole.result.slices);
  CHECK(quanta.result.count == whole.result.count && quanta.result.count > 0);
  for (int i = 0; i < whole.result.count; ++i)
    CHECK(quanta.result.holdsites[i].cx == whole.result.holdsites[i].cx &&
          quanta.result.holdsites[i].cy == whole.result.holdsites[i].cy &&
          quanta.result.holdsites[i].angle_deg == whole.result.holdsites[i].angle_deg);
  // The trace: one VisionSlice per charge, one VisionDone per frame, at the end of the last charge.
  int slices = 0, dones = 0;
  std::int64_t done_at = -1;
  for (const auto& e : t_quanta.events()) {
    slices += e.kind == holdsite::EventKind::VisionSlice;
    if (e.kind == holdsite::EventKind::VisionDone) ++dones, done_at = e.utime;
  }
  CHECK(slices == quanta.charges);
  CHECK(dones == 1 && done_at == quanta.cost);
}

void mixed_bin_scores_by_the_best_filter() {
  using namespace holdsite;
  const auto frame = reference_frame(128, 128, 3);
  Trace trace;
  VisionTask task(DetectorConfig{}, FailureMemoryConfig{}, CpuConfig{}, 128, 128, trace);  // designed by default
  std::vector<DesignedFilter> designs;
  std::vector<Rescorer> filters;
  for (const char* part : {"connecting_rod", "yoke"}) {
    designs.push_back(design_filter(DesignGeometry::of(part, 0.028, 0.0028, 128)));
    filters.emplace_back(designs.back().templ, designs.back().rows, designs.back().cols, RescoreScore::NCC);
  }
  CHECK(!task.set_rescorers(2, filters, {{"connecting_rod", 0.0028}, {"yoke", 0.0028}}));
  CHECK(!task.set_rescorers(0, filters, {{"connecting_rod", 0.0028}}));  // one info per filter
  CHECK(task.set_rescorers(0, filters, {{"connecting_rod", 0.0028}, {"yoke", 0.0028}}));
  CHECK(task.submit(0, 1, 0, frame.data(), 128, 128));
  std::int64_t now = 0;
  while (task.has_work()) now += task.run_slice(now);
  const auto& r = task.result(0);
  CHECK(r.ready && r.rescored && r.count == 10);  // the proposer kept [rescore] candidates
  std::uint64_t ops = 0;
  for (int i = 0; i < r.count; ++i) {
    const Holdsite& h = r.holdsites[i];
    double s[2];
    for (int k = 0; k < 2; ++k) {
      Rescorer alone(designs[static_cast<std::size_t>(k)].templ, designs[static_cast<std::size_t>(k)].rows,
                     designs[static_cast<std::size_t>(k)].cols, RescoreScore::NCC);
      s[k] = alone.score(Gray8View(frame.data(), 128, 128), h.cx, h.cy, h.angle_deg);
      ops += alone.ops();
    }
    CHECK(h.score == std::max(s[0], s[1]));
    CHECK(h.rank == i + 1 && (i == 0 || r.holdsites[i - 1].score >= h.score));
  }
  CHECK(r.rescore_ops == ops);
}

// Flat bright squares (a lip fits on each, their edges clean) on a dark floor: the cup's sites.
void cup_bin_with_every_top_inhibited_is_not_empty() {
  using namespace holdsite;
  const int w = 128, h = 128;
  std::vector<std::uint8_t> img(static_cast<std::size_t>(w) * h, 10), dark(img);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x)
      if (((x / 40) + (y / 40)) % 2 == 0 && x % 40 >= 8 && y % 40 >= 8 && x % 40 < 32 && y % 40 < 32)
        img[static_cast<std::size_t>(y) * w + x] = static_cast<std::uint8_t>(200 + (x + 3 * y) % 3);
  Trace trace;
  VisionTask task(DetectorConfig{}, FailureMemoryConfig{}, CpuConfig{}, w, h, trace, ProposerMethod::Cup);
  const auto analyse = [&](const std::vector<std::uint8_t>& frame, int index) {
    CHECK(task.submit(0, index, 0, frame.data(), w, h));
    while (task.has_work()) task.run_slice(0);
    return task.result(0);
  };
  auto r = analyse(img, 1);
  const int tops = r.count;
  CHECK(tops > 0 && !r.empty && r.sees_parts);
  // Two failures at every aim make each top inhibited for good.
  for (int round = 0; round < 2; ++round)
    for (int i = 0; i < tops; ++i) task.report_failure(0, static_cast<int>(r.holdsites[i].cx + 0.5), static_cast<int>(r.holdsites[i].cy + 0.5));
  r = analyse(img, 2);
  std::printf("cup: %d tops, then %d proposed with all inhibited (empty %d, sees parts %d)\n", tops, r.count, r.empty, r.sees_parts);
  CHECK(r.count == 0 && !r.empty && r.sees_parts);
  r = analyse(dark, 3);  // nothing on the floor reaches T
  CHECK(r.count == 0 && r.empty && !r.sees_parts);

  // Both tools: the cup's stage on the same frames decides its own verdict the same way.
  VisionTask both(DetectorConfig{}, FailureMemoryConfig{}, CpuConfig{}, w, h, trace, ProposerMethod::Pj, 1, RescoreConfig{},
                  CameraKind::Intensity, true);
  const auto analyse_cup = [&](const std::vector<std::uint8_t>& frame, int index) {
    CHECK(both.submit(0, index, 0, frame.data(), w, h));
    while (both.has_work()) both.run_slice(0);
    return both.cup_result(0);
  };
  auto c = analyse_cup(img, 1);
  CHECK(c.count == tops && !c.empty && c.sees_parts);
  for (int round = 0; round < 2; ++round)
    for (int i = 0; i < tops; ++i)
      both.report_failure(0, static_cast<int>(c.holdsites[i].cx + 0.5), static_cast<int>(c.holdsites[i].cy + 0.5), 1);
  c = analyse_cup(img, 2);
  CHECK(c.count == 0 && !c.empty && c.sees_parts);
  c = analyse_cup(dark, 3);
  CHECK(c.count == 0 && c.empty && !c.sees_parts);
}

}  // namespace

int main() {
  cup_bin_with_every_top_inhibited_is_not_empty();
  mixed_bin_scores_by_the_best_filter();
  detector_slices_are_bounded();
  quanta_charge_the_same_work();
  return check_summary();
}
