// Proves the embedded-style property: once a Detector is configured, running it on frame after
// frame (with a failure memory) allocates nothing. Every operator new in this process is
// counted; the count must not move across repeated detect() and incremental step() calls.
#include <atomic>
#include <cstdio>
#include <cstdlib>
#include <new>
#include <random>
#include <thread>
#include <vector>

#include "check.hpp"
#include "holdsite/vision/baselines.hpp"
#include "holdsite/vision/cup_proposer.hpp"
#include "holdsite/vision/detector.hpp"
#include "holdsite/control/vision_task.hpp"
#include "holdsite/vision/rescore.hpp"

static std::atomic<long> g_allocations{0};

void* operator new(std::size_t n) {
  ++g_allocations;
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }


template <typename T>
static void run_case(int w, int h, int max_value, holdsite::AngleMethod method) {
  std::mt19937 rng(12345);
  std::vector<std::vector<T>> frames(4, std::vector<T>(static_cast<std::size_t>(w) * h));
  for (auto& f : frames)
    for (auto& v : f) v = static_cast<T>(rng() % (max_value + 1));
  holdsite::DetectorConfig cfg;
  cfg.T = 5.0;
  cfg.angle_method = method;
  cfg.footprint_check = true;
  holdsite::Detector det(cfg, w, h, static_cast<std::uint32_t>(max_value));
  // The finger footprints' check too, set again before each frame as the vision task sets each
  // bin's (two sizes, as two cameras' scales).
  const bool depth = sizeof(T) == 2;
  const double falloff = depth ? 0.0 : 100.0;
  const holdsite::FingerFootprint feet[2] = {{5.4, 2.9, 5.8, 12.0, falloff}, {5.6, 3.0, 6.0, 11.8, falloff}};
  det.set_footprint(feet[0]);
  holdsite::FailureMemory memory;
  det.detect(holdsite::ImageView<T>(frames[0].data(), w, h), &memory);  // warm-up

  const long before = g_allocations.load();
  int found = 0, checked = 0;
  for (int round = 0; round < 50; ++round) {
    const auto& f = frames[static_cast<std::size_t>(round) % frames.size()];
    det.set_footprint(feet[round % 2]);
    const int n = det.detect(holdsite::ImageView<T>(f.data(), w, h), &memory);
    found += n;
    for (int i = 0; i < n; ++i) checked += det.holdsite(i).footprint_checked;
    if (n > 0) memory.record_failure(det.holdsite(0).x, det.holdsite(0).y);
    // The incremental interface the executive uses.
    det.begin(holdsite::ImageView<T>(f.data(), w, h), &memory);
    while (det.step()) {
    }
  }
  const long after = g_allocations.load();
  std::printf("%dx%d %s: %ld allocations over 100 frames, %d holdsites\n", w, h, sizeof(T) == 1 ? "uint8" : "uint16",
              after - before, found);
  CHECK(after == before);
  CHECK(found > 0);  // the frames really were analysed
  CHECK(checked == found);
}

// The baselines run under the executive too: the same no-allocation contract.
static void run_baselines() {
  const int w = 128, h = 128;
  std::mt19937 rng(7);
  std::vector<std::uint8_t> img(static_cast<std::size_t>(w) * h);
  for (auto& v : img) v = static_cast<std::uint8_t>(rng() % 256);
  holdsite::DetectorConfig cfg;
  holdsite::BlindProposer blind(cfg, w, h, 3);
  holdsite::BrightestSpotProposer bright(cfg, w, h);
  holdsite::FailureMemory memory;
  holdsite::Proposer* ps[] = {&blind, &bright};
  for (auto* p : ps) {
    p->begin(holdsite::Gray8View(img.data(), w, h), &memory);
    while (p->step()) {
    }
  }
  const long before = g_allocations.load();
  int found = 0;
  for (int round = 0; round < 30; ++round)
    for (auto* p : ps) {
      p->begin(holdsite::Gray8View(img.data(), w, h), &memory);
      while (p->step()) {
      }
      found += p->count();
      if (p->count() > 0) memory.record_failure(p->holdsite(0).x, p->holdsite(0).y);
    }
  std::printf("baselines: %ld allocations over 60 frames, %d holdsites\n", g_allocations.load() - before, found);
  CHECK(g_allocations.load() == before);
  CHECK(found > 0);
}

// The rescoring stage inside the vision task, as the controller runs it: frames submitted and
// analysed slice by slice (PJ candidates, then one score per slice) allocate nothing.
static void run_rescoring() {
  const int w = 128, h = 128;
  std::mt19937 rng(11);
  std::vector<std::uint8_t> img(static_cast<std::size_t>(w) * h);
  for (auto& v : img) v = static_cast<std::uint8_t>(rng() % 256);
  holdsite::RescoreConfig rc;
  rc.filter = "in-memory";
  rc.candidates = 12;
  rc.file.rows = 9, rc.file.cols = 19, rc.file.score = holdsite::RescoreScore::NCC;
  for (int i = 0; i < 9 * 19; ++i) rc.file.templ.push_back(std::abs(i % 19 - 9) <= 3 ? 200.0 : 140.0);
  holdsite::DetectorConfig cfg;
  cfg.T = 5.0;
  holdsite::Trace trace(1 << 16);
  holdsite::VisionTask task(cfg, holdsite::FailureMemoryConfig{}, holdsite::CpuConfig{}, w, h, trace, holdsite::ProposerMethod::Pj, 1, rc);
  auto analyse = [&](int index) {
    task.submit(index % 2, index, 0, img.data(), w, h);
    // Odd frames charged in quanta of 1 µs (slices here cost a few µs), as the executive does
    // when a slice is dearer than [executive] max_slice_seconds.
    while (task.has_work()) task.run_slice(0, index % 2 ? 1 : 0);
  };
  analyse(0);
  analyse(1);
  const long before = g_allocations.load();
  int found = 0;
  std::uint64_t rescore_ops = 0;
  for (int round = 2; round < 42; ++round) {
    analyse(round);
    const auto& r = task.result(round % 2);
    found += r.count;
    rescore_ops += r.rescore_ops;
    if (r.count > 0) task.report_failure(round % 2, r.holdsites[0].x, r.holdsites[0].y);
  }
  std::printf("rescoring: %ld allocations over 40 frames, %d holdsites, %llu rescoring ops\n", g_allocations.load() - before,
              found, static_cast<unsigned long long>(rescore_ops));
  CHECK(g_allocations.load() == before);
  CHECK(found > 0);
  CHECK(rescore_ops > 0);
}

// A depth camera's checks in the rescoring stage (the jaw check and the section check along the
// section) read the height image candidate by candidate without a buffer of their own.
static void run_depth_checks() {
  const int w = 128, h = 128;
  std::mt19937 rng(13);
  std::vector<std::uint16_t> img(static_cast<std::size_t>(w) * h);
  for (auto& v : img) v = static_cast<std::uint16_t>(50000 + rng() % 300);
  std::vector<double> templ;
  for (int i = 0; i < 9 * 19; ++i) templ.push_back(std::abs(i % 19 - 9) <= 3 ? 120.0 : 0.0);
  holdsite::Rescorer r(templ, 9, 19, holdsite::RescoreScore::NCC);
  r.set_jaw_check(7, 5, 7, 100.0);
  r.set_section_check(11, 60.0);
  const holdsite::Gray16View view(img.data(), w, h);
  double sum = r.score(view, 64.0, 64.0, 30.0);
  const long before = g_allocations.load();
  for (int k = 0; k < 400; ++k) sum += r.score(view, 5.0 + (k * 7) % 118, 3.0 + (k * 13) % 120, k * 0.9);
  std::printf("depth checks: %ld allocations over 400 candidates (score sum %.3f)\n", g_allocations.load() - before, sum);
  CHECK(g_allocations.load() == before);
  CHECK(r.ops() > 0);
}

// The vacuum cup's proposer, alone and inside the vision task as the controller runs it ([detector]
// method = "cup"), with the failure memory filling up: flat bright plates (a lip fits on each) on a
// dark floor, a little noise.
static void run_cup() {
  const int w = 128, h = 128;
  std::mt19937 rng(5);
  std::vector<std::uint8_t> img(static_cast<std::size_t>(w) * h);
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const bool plate = ((x / 32) + (y / 32)) % 2 == 0 && x % 32 > 4 && y % 32 > 4;
      img[static_cast<std::size_t>(y) * w + x] = static_cast<std::uint8_t>((plate ? 150 + (x / 32) * 15 : 40) + rng() % 5);
    }
  holdsite::DetectorConfig cfg;
  holdsite::CupProposer cup(cfg, w, h);
  holdsite::FailureMemory memory;
  cup.begin(holdsite::Gray8View(img.data(), w, h), &memory);
  while (cup.step()) {
  }
  holdsite::Trace trace(1 << 16);
  holdsite::VisionTask task(cfg, holdsite::FailureMemoryConfig{}, holdsite::CpuConfig{}, w, h, trace, holdsite::ProposerMethod::Cup);
  auto analyse = [&](int index) {
    task.submit(index % 2, index, 0, img.data(), w, h);
    while (task.has_work()) task.run_slice(0, index % 2 ? 1 : 0);
  };
  analyse(0);
  analyse(1);
  const long before = g_allocations.load();
  int found = 0, found_task = 0;
  for (int round = 2; round < 42; ++round) {
    cup.begin(holdsite::Gray8View(img.data(), w, h), &memory);
    while (cup.step()) {
    }
    found += cup.count();
    if (cup.count() > 0) memory.record_failure(static_cast<int>(cup.holdsite(0).cx), static_cast<int>(cup.holdsite(0).cy));
    analyse(round);
    const auto& r = task.result(round % 2);
    found_task += r.count;
    if (r.count > 0) task.report_failure(round % 2, static_cast<int>(r.holdsites[0].cx), static_cast<int>(r.holdsites[0].cy));
  }
  std::printf("cup: %ld allocations over 80 frames, %d + %d holdsites\n", g_allocations.load() - before, found, found_task);
  CHECK(g_allocations.load() == before);
  CHECK(found > 0 && found_task > 0);
}

// Row bands over threads: the same responses, peaks and holdsites as one thread, on frame after
// frame, with no allocation after configuration (the pool is made by the constructor).
template <typename T>
static void run_threads(int w, int h, int stride, int max_value) {
  std::mt19937 rng(99);
  std::vector<T> img(static_cast<std::size_t>(w) * h);
  for (auto& v : img) v = static_cast<T>(rng() % (max_value + 1));
  holdsite::DetectorConfig cfg;
  cfg.T = 5.0;
  cfg.stride = stride;
  cfg.threads = 1;
  holdsite::Detector one(cfg, w, h, static_cast<std::uint32_t>(max_value));
  cfg.threads = 2;
  holdsite::Detector two(cfg, w, h, static_cast<std::uint32_t>(max_value));
  cfg.threads = 0;
  holdsite::Detector automatic(cfg, w, h, static_cast<std::uint32_t>(max_value));
  CHECK(two.filter().threads() == 2);
  CHECK(automatic.filter().threads() == (static_cast<long long>(w) * h >= 1024LL * 1024 && std::thread::hardware_concurrency() >= 2 ? 2 : 1));
  const holdsite::ImageView<T> view(img.data(), w, h);
  two.detect(view);  // warm-up
  const long before = g_allocations.load();
  for (int round = 0; round < 3; ++round) {
    const int n1 = one.detect(view), n2 = two.detect(view);
    CHECK(n1 == n2 && n1 > 0);
    for (int i = 0; i < n1 && i < n2; ++i) {
      CHECK(one.holdsite(i).x == two.holdsite(i).x && one.holdsite(i).y == two.holdsite(i).y);
      CHECK(one.holdsite(i).angle_deg == two.holdsite(i).angle_deg);
    }
    const holdsite::Grid& g = one.grid();
    bool same = true;
    for (int k = 0; k < g.size(); ++k) same &= one.filter().magnitude()[k] == two.filter().magnitude()[k];
    CHECK(same);
    img[static_cast<std::size_t>(round) * 977] ^= 0x5A;  // the next frame differs a little
  }
  std::printf("%dx%d stride %d %s: threads 2 agree with 1; %ld allocations\n", w, h, stride, sizeof(T) == 1 ? "uint8" : "uint16",
              g_allocations.load() - before);
  CHECK(g_allocations.load() == before);
  // The workers run ahead of the steps, but what a step releases and charges is fixed: the
  // operation count after every slice is the same on every frame of the same picture, however
  // far a worker got. And a frame abandoned after a few slices (the workers still in its blocks)
  // leaves nothing behind in the next.
  std::vector<std::uint64_t> first, again;
  for (std::vector<std::uint64_t>* trace : {&first, &again}) {
    trace->clear();
    two.begin(view);
    while (two.step()) trace->push_back(two.ops());
  }
  CHECK(!first.empty() && first == again);
  for (int abandon = 1; abandon <= 3; ++abandon) {
    std::vector<T> other(img.size());
    for (auto& v : other) v = static_cast<T>(rng() % (max_value + 1));
    two.begin(holdsite::ImageView<T>(other.data(), w, h));
    for (int k = 0; k < abandon; ++k) two.step();
    two.begin(view);
    std::vector<std::uint64_t> trace;
    while (two.step()) trace.push_back(two.ops());
    CHECK(trace == first);
    const int n1 = one.detect(view);
    CHECK(n1 == two.count());
    for (int i = 0; i < n1 && i < two.count(); ++i) CHECK(one.holdsite(i).angle_deg == two.holdsite(i).angle_deg);
  }
}

int main() {
  // Line by line: a crash part way must still show which case got how far (ctest keeps the output).
  std::setvbuf(stdout, nullptr, _IOLBF, 0);
  run_baselines();
  run_cup();
  run_rescoring();
  run_depth_checks();
  run_case<std::uint8_t>(128, 128, 255, holdsite::AngleMethod::Paper);
  run_case<std::uint8_t>(301, 203, 255, holdsite::AngleMethod::Steerable);
  run_case<std::uint16_t>(128, 96, 65535, holdsite::AngleMethod::Paper);
  run_case<std::uint8_t>(128, 128, 255, holdsite::AngleMethod::Harmonic);
  run_case<std::uint16_t>(130, 97, 65535, holdsite::AngleMethod::Harmonic);
  run_threads<std::uint8_t>(1030, 1024, 2, 255);
  run_threads<std::uint8_t>(517, 300, 1, 255);
  run_threads<std::uint16_t>(400, 333, 2, 65535);
  run_threads<std::uint8_t>(257, 199, 3, 255);
  // The counter itself works: a vector must register.
  const long before = g_allocations.load();
  { std::vector<int> v(10); (void)v; }
  CHECK(g_allocations.load() == before + 1);
  return check_summary();
}
