// Latency of the holdsite vision pipeline beside OpenCV float baselines, measured in one run.
//
//   holdsite-bench-vision [--reps N] [--sizes 128,256,512,1024] [--json]
//   holdsite-bench-vision --smoke [--reps N] [--sizes 128]
//   holdsite-bench-vision --stages [--reps N] [--sizes 128]
//   holdsite-bench-vision --kernels [--reps N]
//   holdsite-bench-vision --gathers
//
// Full pipeline = PJ filter at 0° and 90° (running sums, integers) + ordered peak list + the
// clearance ranking of 16 candidates with their angles + refinement of S = 5, filter (9, 4, 7)
// at stride 2 whatever the library's defaults. Baselines compute the same two filters, clipping
// and M = R0 + R90 in float: cv::sepFilter2D, cv::filter2D and a naive direct convolution, all
// single-threaded. Each baseline's M is checked against ours before it is timed. Beside them:
// 16-bit input (the same picture × 257), and from 1024² up the filter on one thread and on two.
//
// --smoke: only the full pipeline and sepFilter2D, timed in alternating rounds so that a load
// that comes and goes hits both alike, and their ratio of medians (the CI smoke benchmark).
// --stages: the full pipeline by stage, through the slices the executive runs (the filter rows
// with their peak scan, the candidates' angles and bands, the refinements), and the filter
// alone; medians and tenth percentiles in ns, and ns per input pixel. Each slice is timed on its
// own, so the total carries the clock reads of about 80 slices at 128².
// --gathers: what one AVX2 gather of eight 4-byte words costs on this machine against eight scalar
// loads of the same words (ns, the best of 7 batches of 2^22). Where the microcode mitigates Gather
// Data Sampling a gather costs several times the loads, and the band reads load their words one
// by one for that reason (detector.cpp); the full run reports the pair beside its tables.
// --kernels: the harmonic angle's two kernels alone (HarmonicPJ::components, 8-bit) for the six
// windows of the window-size table, ns per candidate: the fastest of N batches of 64 centres on
// a noise image of 256², so what it measures is the kernel's arithmetic, not the load.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>
#include <string>
#include <vector>

#include <time.h>

#if defined(__x86_64__) && defined(__GNUC__)
#include <immintrin.h>
#define HOLDSITE_BENCH_X86 1
#endif

#include "holdsite/vision/detector.hpp"

using Clock = std::chrono::steady_clock;
using holdsite::PJWindow;

namespace {

struct Stats {
  double median_us, p99_us, max_us;
};

template <typename F>
Stats time_it(F&& f, int reps) {
  f();  // warm-up
  std::vector<double> t(static_cast<std::size_t>(reps));
  for (int i = 0; i < reps; ++i) {
    const auto a = Clock::now();
    f();
    t[static_cast<std::size_t>(i)] = std::chrono::duration<double, std::micro>(Clock::now() - a).count();
  }
  std::sort(t.begin(), t.end());
  const auto q = [&](double p) { return t[std::min(t.size() - 1, static_cast<std::size_t>(p * (t.size() - 1) + 0.5))]; };
  return {q(0.5), q(0.99), t.back()};
}

// Median CPU time of the calling thread per call, µs: with filter threads, the share of the frame
// the caller computed itself, whether or not the machine had a second core free at the time.
template <typename F>
double caller_cpu_us(F&& f, int reps) {
  std::vector<double> t(static_cast<std::size_t>(reps));
  for (int i = 0; i < reps; ++i) {
    timespec a{}, b{};
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &a);
    f();
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &b);
    t[static_cast<std::size_t>(i)] = (b.tv_sec - a.tv_sec) * 1e6 + (b.tv_nsec - a.tv_nsec) * 1e-3;
  }
  std::sort(t.begin(), t.end());
  return t[t.size() / 2];
}

cv::Mat test_image(int n) {
  // Structured, not white: smoothed noise plus bright bars, so peaks and angles do real work.
  cv::Mat noise(n, n, CV_8UC1);
  cv::RNG rng(1234);
  rng.fill(noise, cv::RNG::UNIFORM, 0, 256);
  cv::Mat img;
  cv::GaussianBlur(noise, img, cv::Size(0, 0), 1.5);
  for (int k = 0; k < n / 8; ++k) {
    const cv::Point a(rng.uniform(0, n), rng.uniform(0, n));
    const double t = rng.uniform(0.0, CV_PI);
    const cv::Point b(a.x + static_cast<int>(n / 6 * std::cos(t)), a.y + static_cast<int>(n / 6 * std::sin(t)));
    cv::line(img, a, b, cv::Scalar(200 + rng.uniform(0, 55)), 7);
  }
  return img;
}

// 1-D kernels of the PJ filter in gray levels: along the closing axis and across it.
void pj_kernels(const PJWindow& w, cv::Mat& along, cv::Mat& across) {
  const int len = 2 * w.Lm + w.Lp;
  along.create(1, len, CV_32F);
  for (int i = 0; i < len; ++i) {
    const bool plus = i >= w.Lm && i < w.Lm + w.Lp;
    along.at<float>(0, i) = plus ? 1.0f / (w.W * w.Lp) : -1.0f / (2.0f * w.W * w.Lm);
  }
  across = cv::Mat::ones(1, w.W, CV_32F);
}

struct Baselines {
  PJWindow w;
  cv::Mat along, across, k0, k90, f, r0, r90, m;
  explicit Baselines(const PJWindow& win) : w(win) {
    pj_kernels(w, along, across);
    k0 = across.t() * along;  // rows across, columns along: the 0° filter
    k90 = k0.t();
  }
  void finish() {
    cv::max(r0, 0.0, r0);
    cv::max(r90, 0.0, r90);
    cv::add(r0, r90, m);
  }
  void sep(const cv::Mat& img) {
    img.convertTo(f, CV_32F);
    cv::sepFilter2D(f, r0, CV_32F, along, across.t(), cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
    cv::sepFilter2D(f, r90, CV_32F, across, along.t(), cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
    finish();
  }
  void full2d(const cv::Mat& img) {
    img.convertTo(f, CV_32F);
    cv::filter2D(f, r0, CV_32F, k0, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
    cv::filter2D(f, r90, CV_32F, k90, cv::Point(-1, -1), 0, cv::BORDER_REPLICATE);
    finish();
  }
  void naive(const cv::Mat& img) {
    const int n = img.rows, hl = w.half_length(), hw = w.half_width();
    r0 = cv::Mat::zeros(n, img.cols, CV_32F);
    r90 = cv::Mat::zeros(n, img.cols, CV_32F);
    for (int y = hl; y < n - hl; ++y)
      for (int x = hl; x < img.cols - hl; ++x) {
        float a = 0, b = 0;
        for (int v = -hw; v <= hw; ++v)
          for (int u = -hl; u <= hl; ++u) {
            const float k = along.at<float>(0, u + hl);
            a += k * img.at<std::uint8_t>(y + v, x + u);
            b += k * img.at<std::uint8_t>(y + u, x + v);
          }
        r0.at<float>(y, x) = a;
        r90.at<float>(y, x) = b;
      }
    finish();
  }
};

// Our M (gray levels) at every grid cell must equal the baseline's at the same pixel.
bool check(const holdsite::Detector& det, const cv::Mat& m, const char* name) {
  const holdsite::Grid& g = det.grid();
  const double scale = det.config().window.scale();
  double worst = 0;
  for (int j = 0; j < g.height; ++j)
    for (int i = 0; i < g.width; ++i) {
      const double ours = det.filter().magnitude()[j * g.width + i] * scale;
      worst = std::max(worst, std::abs(ours - m.at<float>(g.y(j), g.x(i))));
    }
  if (worst > 1e-2) {
    std::fprintf(stderr, "sanity check failed: %s differs from holdsite by %.4f gray levels\n", name, worst);
    return false;
  }
  return true;
}

// JSON has no NaN: sizes where the naive baseline is skipped (too slow) report null.
std::string naive_json(const Stats& s) {
  if (std::isnan(s.median_us)) return "null";
  char b[96];
  std::snprintf(b, sizeof b, "[%.2f, %.2f, %.2f]", s.median_us, s.p99_us, s.max_us);
  return b;
}

}  // namespace

// The measured configuration, fixed here so that other work on the defaults does not move it.
holdsite::DetectorConfig measured_config() {
  holdsite::DetectorConfig c;
  c.window = PJWindow{9, 4, 7};
  c.S = 5;
  c.T = 10.0;
  c.D = 10.0;
  c.stride = 2;
  c.rank = holdsite::Rank::Clearance;
  c.candidates = 16;
  c.angle_method = holdsite::AngleMethod::Harmonic;
  c.threads = 1;
  return c;
}

#if HOLDSITE_BENCH_X86
volatile std::int32_t g_words_sink;

// The same eight words a step, at offsets that walk a 64 KB table (in L1/L2, as the band reads'
// neighbourhood is): by one gather, or by eight loads assembled into the same vector.
template <bool Gather>
__attribute__((target("avx2"), noinline)) double words_ns(const std::vector<std::int32_t>& table) {
  const __m256i spread = _mm256_setr_epi32(0, 37, 74, 111, 148, 185, 222, 259);
  constexpr int kSteps = 1 << 22;
  double best = 1e300;
  __m256i acc = _mm256_setzero_si256();
  for (int batch = 0; batch < 7; ++batch) {
    const auto t0 = Clock::now();
    for (int i = 0; i < kSteps; ++i) {
      const __m256i idx = _mm256_add_epi32(spread, _mm256_set1_epi32(i & 8191));
      if constexpr (Gather) {
        acc = _mm256_add_epi32(acc, _mm256_i32gather_epi32(table.data(), idx, 4));
      } else {
        alignas(32) std::int32_t at[8];
        _mm256_store_si256(reinterpret_cast<__m256i*>(at), idx);
        const std::int32_t* t = table.data();
        acc = _mm256_add_epi32(acc, _mm256_setr_epi32(t[at[0]], t[at[1]], t[at[2]], t[at[3]], t[at[4]], t[at[5]], t[at[6]], t[at[7]]));
      }
    }
    best = std::min(best, std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / kSteps);
  }
  alignas(32) std::int32_t out[8];
  _mm256_store_si256(reinterpret_cast<__m256i*>(out), acc);
  g_words_sink = out[0];  // keeps the sums, and so the loads, alive
  return best;
}
#endif

// {"gather_ns": g, "scalar_ns": s}, or null without AVX2.
std::string gathers_json() {
#if HOLDSITE_BENCH_X86
  if (__builtin_cpu_supports("avx2")) {
    std::vector<std::int32_t> table(16384, 1);
    char buf[96];
    std::snprintf(buf, sizeof buf, "{\"gather_ns\": %.2f, \"scalar_ns\": %.2f}", words_ns<true>(table), words_ns<false>(table));
    return buf;
  }
#endif
  return "null";
}

// Alternating rounds of the two, medians of all samples: the ratio is what the CI gate reads.
int smoke(const std::vector<int>& sizes, int reps) {
  std::string out = "{\"flags\": \"" HOLDSITE_BENCH_FLAGS "\", \"smoke\": [";
  for (std::size_t si = 0; si < sizes.size(); ++si) {
    const int n = sizes[si];
    const cv::Mat img = test_image(n);
    const holdsite::Gray8View view(img.ptr<std::uint8_t>(), n, n, static_cast<std::ptrdiff_t>(img.step));
    holdsite::Detector det(measured_config(), n, n);
    Baselines base(PJWindow{9, 4, 7});
    det.detect(view);
    base.sep(img);
    std::vector<double> ours, sep;
    const int rounds = 20, per = std::max(1, reps / rounds);
    for (int r = 0; r < rounds; ++r) {
      for (int k = 0; k < per; ++k) {
        const auto a = Clock::now();
        det.detect(view);
        ours.push_back(std::chrono::duration<double, std::micro>(Clock::now() - a).count());
      }
      for (int k = 0; k < per; ++k) {
        const auto a = Clock::now();
        base.sep(img);
        sep.push_back(std::chrono::duration<double, std::micro>(Clock::now() - a).count());
      }
    }
    const auto median = [](std::vector<double> v) {
      std::sort(v.begin(), v.end());
      return v[v.size() / 2];
    };
    const double mo = median(ours), ms = median(sep);
    char buf[256];
    std::snprintf(buf, sizeof buf, "%s{\"n\": %d, \"samples\": %zu, \"holdsite\": %.3f, \"sepFilter2D\": %.3f, \"speedup\": %.3f}",
                  si ? ", " : "", n, ours.size(), mo, ms, ms / mo);
    out += buf;
  }
  std::printf("%s]}\n", out.c_str());
  return 0;
}

// The pipeline's stages, timed slice by slice: with one thread the first grid().height slices are
// the filter rows (each with its peak scan), then one slice per candidate (angle and bands; the
// clearance ranking rides with the last), then one per refined holdsite.
int stages(const std::vector<int>& sizes, int reps) {
  std::string out = "{\"flags\": \"" HOLDSITE_BENCH_FLAGS "\", \"stages\": [";
  for (std::size_t si = 0; si < sizes.size(); ++si) {
    const int n = sizes[si];
    const cv::Mat img = test_image(n);
    const holdsite::Gray8View view(img.ptr<std::uint8_t>(), n, n, static_cast<std::ptrdiff_t>(img.step));
    holdsite::Detector det(measured_config(), n, n);
    holdsite::PJFilter filter(measured_config().window, n, n, measured_config().stride);
    std::vector<double> total, rows, angles, refine, alone;
    const int h = det.grid().height;
    for (int r = 0; r <= reps; ++r) {  // the first round warms up
      double t_rows = 0, t_angles = 0, t_refine = 0;
      const auto a = Clock::now();
      det.begin(view);
      int slice = 0;
      std::vector<double> late;
      auto b = Clock::now();
      t_rows += std::chrono::duration<double, std::nano>(b - a).count();
      for (bool more = true; more; ++slice) {
        const auto c = Clock::now();
        more = det.step();
        const double dt = std::chrono::duration<double, std::nano>(Clock::now() - c).count();
        if (slice < h) t_rows += dt;
        else late.push_back(dt);
      }
      const double t_total = std::chrono::duration<double, std::nano>(Clock::now() - a).count();
      const std::size_t refined = static_cast<std::size_t>(det.count());
      for (std::size_t k = 0; k < late.size(); ++k) (k + refined < late.size() ? t_angles : t_refine) += late[k];
      const auto f = Clock::now();
      filter.run(view);
      const double t_alone = std::chrono::duration<double, std::nano>(Clock::now() - f).count();
      if (r == 0) continue;
      total.push_back(t_total), rows.push_back(t_rows), angles.push_back(t_angles), refine.push_back(t_refine);
      alone.push_back(t_alone);
    }
    // Medians, and tenth percentiles: on a shared machine the latter are nearer an idle core's.
    for (const double q : {0.5, 0.1}) {
      const auto at = [q](std::vector<double> v) {
        std::sort(v.begin(), v.end());
        return v[static_cast<std::size_t>(q * static_cast<double>(v.size() - 1))];
      };
      const double px = static_cast<double>(n) * n;
      const double mt = at(total), mr = at(rows), ma = at(angles), mf = at(refine), mo = at(alone);
      char buf[512];
      std::snprintf(buf, sizeof buf,
                    "%s{\"n\": %d, \"quantile\": %.1f, \"reps\": %d, \"total_ns\": %.0f, \"filter_rows_ns\": %.0f, "
                    "\"filter_alone_ns\": %.0f, \"peak_scan_ns\": %.0f, \"angles_ns\": %.0f, \"refine_ns\": %.0f, "
                    "\"total_ns_per_px\": %.3f, \"filter_ns_per_px\": %.3f}",
                    si || q < 0.5 ? ", " : "", n, q, reps, mt, mr, mo, mr - mo, ma, mf, mt / px, mo / px);
      out += buf;
    }
  }
  std::printf("%s]}\n", out.c_str());
  return 0;
}

int kernels(int reps) {
  const PJWindow windows[] = {{3, 1, 1}, {9, 4, 7}, {15, 6, 9}, {21, 8, 13}, {31, 12, 19}, {41, 16, 25}};
  const int n = 256;
  std::vector<std::uint8_t> img(static_cast<std::size_t>(n) * n);
  std::uint32_t state = 1984;
  for (auto& v : img) v = static_cast<std::uint8_t>((state = state * 1664525u + 1013904223u) >> 24);
  const holdsite::Gray8View view{img.data(), n, n, n};
  std::string out = "{\"flags\": \"" HOLDSITE_BENCH_FLAGS "\", \"kernels\": [";
  double sink = 0.0;
  for (const PJWindow& w : windows) {
    const holdsite::HarmonicPJ h(w);
    double best = 1e300;
    for (int rep = 0; rep < reps; ++rep) {
      const auto t0 = Clock::now();
      for (int k = 0; k < 64; ++k) {
        double c, s;
        h.components(view, 60 + (k * 7) % 130, 60 + (k * 13) % 130, c, s);
        sink += c + s;
      }
      best = std::min(best, std::chrono::duration<double, std::nano>(Clock::now() - t0).count() / 64.0);
    }
    char buf[160];
    std::snprintf(buf, sizeof buf, "%s{\"W\": %d, \"Lm\": %d, \"Lp\": %d, \"radius\": %d, \"ns_per_candidate\": %.1f}",
                  &w == windows ? "" : ", ", w.W, w.Lm, w.Lp, h.radius(), best);
    out += buf;
  }
  out += "], \"checksum\": " + std::to_string(sink) + "}";
  std::puts(out.c_str());
  return 0;
}

int main(int argc, char** argv) {
  int reps = 300;
  std::vector<int> sizes{128, 256, 512, 1024};
  bool json = false, smoke_mode = false, stages_mode = false, kernels_mode = false, gathers_mode = false;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--smoke")) {
      smoke_mode = true;
    } else if (!std::strcmp(argv[i], "--stages")) {
      stages_mode = true;
    } else if (!std::strcmp(argv[i], "--kernels")) {
      kernels_mode = true;
    } else if (!std::strcmp(argv[i], "--gathers")) {
      gathers_mode = true;
    } else if (!std::strcmp(argv[i], "--reps") && i + 1 < argc) {
      reps = std::atoi(argv[++i]);
    } else if (!std::strcmp(argv[i], "--sizes") && i + 1 < argc) {
      sizes.clear();
      for (char* s = std::strtok(argv[++i], ","); s; s = std::strtok(nullptr, ",")) sizes.push_back(std::atoi(s));
    } else if (!std::strcmp(argv[i], "--json")) {
      json = true;
    } else {
      std::fprintf(stderr, "usage: %s [--reps N] [--sizes 128,256,...] [--json] [--smoke | --stages | --kernels | --gathers]\n", argv[0]);
      return 2;
    }
  }
  if (reps < 5) reps = 5;
  for (const int n : sizes)
    if (n < 32 || n > 8192) {
      std::fprintf(stderr, "--sizes: each size must be in 32..8192, got %d\n", n);
      return 2;
    }
  cv::setNumThreads(1);
  if (smoke_mode) return smoke(sizes, reps);
  if (stages_mode) return stages(sizes, reps);
  if (kernels_mode) return kernels(reps);
  if (gathers_mode) {
    std::printf("{\"flags\": \"" HOLDSITE_BENCH_FLAGS "\", \"gathers\": %s}\n", gathers_json().c_str());
    return 0;
  }
  bool ok = true;
  std::string out = "{\"flags\": \"" HOLDSITE_BENCH_FLAGS "\", \"reps\": " + std::to_string(reps) + ", \"sizes\": [";
  char buf[512];
  for (std::size_t si = 0; si < sizes.size(); ++si) {
    const int n = sizes[si];
    const cv::Mat img = test_image(n);
    const holdsite::Gray8View view(img.ptr<std::uint8_t>(), n, n, static_cast<std::ptrdiff_t>(img.step));
    const holdsite::DetectorConfig cfg = measured_config();
    holdsite::Detector det(cfg, n, n);
    holdsite::DetectorConfig cfg1 = cfg;
    cfg1.stride = 1;
    holdsite::Detector det1(cfg1, n, n);
    holdsite::DetectorConfig cfgm = cfg;  // the paper's list: no clearance re-ranking
    cfgm.rank = holdsite::Rank::Magnitude;
    holdsite::Detector detm(cfgm, n, n);
    Baselines base(cfg.window);
    int found = 0;
    const Stats ours = time_it([&] { found = det.detect(view); }, reps);
    const Stats ours1 = time_it([&] { det1.detect(view); }, std::max(5, reps / 4));
    const Stats oursm = time_it([&] { detm.detect(view); }, reps);
    // 16-bit input: the same picture scaled to the full 16-bit range (every 8-bit level × 257).
    cv::Mat img16;
    img.convertTo(img16, CV_16U, 257.0);
    const holdsite::Gray16View view16(img16.ptr<std::uint16_t>(), n, n, static_cast<std::ptrdiff_t>(img16.step1()));
    holdsite::Detector det16(cfg, n, n, 65535);
    int found16 = 0;
    const Stats ours16 = time_it([&] { found16 = det16.detect(view16); }, reps);
    ok &= found16 == cfg.S;
    // Threads: the filter's row bands on two threads against one, from 1024² up.
    Stats thr1{NAN, NAN, NAN}, thr2{NAN, NAN, NAN};
    double cpu1 = NAN, cpu2 = NAN;
    if (n >= 1024) {
      holdsite::DetectorConfig c2 = cfg;
      c2.threads = 2;
      holdsite::Detector det2(c2, n, n);
      thr2 = time_it([&] { det2.detect(view); }, reps);
      thr1 = time_it([&] { det.detect(view); }, reps);
      cpu2 = caller_cpu_us([&] { det2.detect(view); }, std::max(5, reps / 4));
      cpu1 = caller_cpu_us([&] { det.detect(view); }, std::max(5, reps / 4));
      for (int i = 0; i < det.count(); ++i) ok &= det.holdsite(i).x == det2.holdsite(i).x && det.holdsite(i).y == det2.holdsite(i).y;
    }
    base.sep(img);
    ok &= check(det1, base.m, "sepFilter2D");
    const Stats sep = time_it([&] { base.sep(img); }, std::max(5, reps / 4));
    base.full2d(img);
    ok &= check(det1, base.m, "filter2D");
    const Stats f2d = time_it([&] { base.full2d(img); }, std::max(5, reps / 4));
    Stats nv{NAN, NAN, NAN};
    if (n <= 512) {
      base.naive(img);
      ok &= check(det1, base.m, "naive");
      nv = time_it([&] { base.naive(img); }, n <= 256 ? 10 : 5);
    }
    ok &= found == cfg.S;
    std::snprintf(buf, sizeof buf, "%s{\"n\": %d, \"holdsite_u16\": %s, \"holdsite_threads1\": %s, \"holdsite_threads2\": %s, ",
                  si ? ", " : "", n, naive_json(ours16).c_str(), naive_json(thr1).c_str(), naive_json(thr2).c_str());
    out += buf;
    if (std::isnan(cpu1)) std::snprintf(buf, sizeof buf, "\"caller_cpu_threads1\": null, \"caller_cpu_threads2\": null, ");
    else std::snprintf(buf, sizeof buf, "\"caller_cpu_threads1\": %.2f, \"caller_cpu_threads2\": %.2f, ", cpu1, cpu2);
    out += buf;
    std::snprintf(buf, sizeof buf,
                  "%s\"holdsites\": %d, \"ops\": %llu, "
                  "\"holdsite\": [%.2f, %.2f, %.2f], \"holdsite_stride1\": [%.2f, %.2f, %.2f], \"holdsite_magnitude\": [%.2f, %.2f, %.2f], "
                  "\"sepFilter2D\": [%.2f, %.2f, %.2f], \"filter2D\": [%.2f, %.2f, %.2f], \"naive\": %s}",
                  "", found, static_cast<unsigned long long>(det.ops()), ours.median_us, ours.p99_us,
                  ours.max_us, ours1.median_us, ours1.p99_us, ours1.max_us, oursm.median_us, oursm.p99_us, oursm.max_us, sep.median_us, sep.p99_us, sep.max_us,
                  f2d.median_us, f2d.p99_us, f2d.max_us, naive_json(nv).c_str());
    out += buf;
  }
  out += "], \"windows\": [";
  // Latency against window size at a fixed image size: running sums should be flat.
  const int n = 256;
  const cv::Mat img = test_image(n);
  const holdsite::Gray8View view(img.ptr<std::uint8_t>(), n, n, static_cast<std::ptrdiff_t>(img.step));
  const PJWindow windows[] = {{3, 1, 1}, {9, 4, 7}, {15, 6, 9}, {21, 8, 13}, {31, 12, 19}, {41, 16, 25}};
  bool first = true;
  for (const PJWindow& w : windows) {
    holdsite::DetectorConfig cfg = measured_config();
    cfg.window = w;
    holdsite::Detector det(cfg, n, n);
    Baselines base(w);
    const Stats ours = time_it([&] { det.detect(view); }, reps);
    const Stats sep = time_it([&] { base.sep(img); }, std::max(5, reps / 4));
    std::snprintf(buf, sizeof buf, "%s{\"W\": %d, \"Lm\": %d, \"Lp\": %d, \"n\": %d, \"holdsite\": [%.2f, %.2f, %.2f], \"sepFilter2D\": [%.2f, %.2f, %.2f]}",
                  first ? "" : ", ", w.W, w.Lm, w.Lp, n, ours.median_us, ours.p99_us, ours.max_us, sep.median_us,
                  sep.p99_us, sep.max_us);
    first = false;
    out += buf;
  }
  out += "], \"gathers\": " + gathers_json() + ", \"sanity_ok\": " + std::string(ok ? "true" : "false") + "}";
  (void)json;  // the output is JSON either way; bench/bench_vision.py turns it into a table
  std::printf("%s\n", out.c_str());
  return ok ? 0 : 1;
}
