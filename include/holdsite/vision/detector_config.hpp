// The detector's configuration ([detector] of cell.toml; what each key means, its unit and its
// default: the key table in src/control/config.cpp, `holdsited --print-config`, docs/cli.md).
// Shared by the Detector, the cup's proposer and the baselines, which take the same sizes and limits.
#pragma once

#include "holdsite/vision/cup_filter.hpp"
#include "holdsite/vision/orientation.hpp"
#include "holdsite/vision/pj_filter.hpp"

namespace holdsite {

enum class Rank { Magnitude, Clearance };

struct DetectorConfig {
  PJWindow window{9, 4, 7};  // (W, Lm, Lp)
  int S = 5;
  double T = 10.0;
  double D = 10.0;
  int stride = 2;  // the paper's half resolution
  AngleMethod angle_method = AngleMethod::Harmonic;  // the most accurate (tests/vision/test_detector_accuracy.py)
  Rank rank = Rank::Clearance;
  int candidates = 16;
  // rank = clearance: the finger footprints' check (Detector::set_footprint; the controller sizes
  // them from the hand and the calibration). Off by default: on the tuning seeds it lowered p1 and
  // within three on both cameras (docs/results.md). footprint_margin, mm: the footprints must be
  // clear this far below the fingertips' depth (< 0: a finger may meet something that far above).
  bool footprint_check = false;
  double footprint_margin = 0.0;
  // Filter threads (row bands, pool made at construction): 0 = automatic, two from 1024 × 1024
  // input pixels up when the machine has two cores, else one; 1..64 = that many.
  int threads = 0;
  // 16-bit depth input: millimetres per count, so that T and the responses of a depth image are
  // in mm (8-bit input: gray levels). 0.1 mm, the resolution of industrial bin-picking 3D cameras;
  // a PNG that states its own scale (holdsite.imageio) overrides it in `holdsite detect`.
  double depth_mm_per_count = 0.1;
  // The vacuum cup's filter ([detector] cup_*; method = "cup"): its lip, thresholds and T. S, D and
  // stride are shared with the PJ detector.
  CupConfig cup;
  void validate() const;  // throws ConfigError naming the parameter
};

const char* to_string(Rank r);
Rank rank_from_string(const char* name);  // throws ConfigError naming the choices

}  // namespace holdsite
