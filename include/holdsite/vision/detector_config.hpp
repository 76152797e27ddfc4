// The detector's configuration ([detector] of cell.toml; the keys and their meaning: the key table in
// src/control/config.cpp, `holdsited --print-config`). Shared by the Detector and the baselines, which
// take the same sizes and limits.
#pragma once

#include "holdsite/vision/orientation.hpp"
#include "holdsite/vision/pj_filter.hpp"

namespace holdsite {

enum class Rank { Magnitude, Clearance };

struct DetectorConfig {
  PJWindow window{9, 4, 7};  // (W, Lm, Lp), input pixels
  int S = 5;                 // holdsites kept at most
  double T = 10.0;           // threshold on M = R0 + R90, gray levels (mean difference)
  double D = 10.0;           // minimum distance between holdsites, input pixels
  int stride = 2;            // output sampling step, input pixels (2: the paper's half resolution)
  AngleMethod angle_method = AngleMethod::Steerable;  // the more accurate on tests/test_accuracy.py
  Rank rank = Rank::Clearance;  // Magnitude: the paper's list; Clearance: re-ranked by the jaws' bands
  int candidates = 16;       // rank = clearance: the first max(S, candidates) peaks are re-ranked (1..64)
  void validate() const;     // throws ConfigError naming the parameter
};

const char* to_string(Rank r);
Rank rank_from_string(const char* name);  // throws ConfigError naming the choices


}  // namespace holdsite
