// The rescoring stage of the hierarchical detector: the PJ filter proposes candidates, a matched
// filter designed from the part and hand models (holdsite design-filter) and trained on failed
// grasps (holdsite train) re-ranks them, and the arm tries the best first.
//
// The filter is a template h (rows × cols) in the pattern frame: columns along the jaws' closing
// direction, rows across it, centre ((cols−1)/2, (rows−1)/2). A candidate at (x, y) with angle θ
// is scored on the image read at (x, y) + u·(cos θ, sin θ) + v·(−sin θ, cos θ) — bilinear, clamped
// to the edge, the same rotated coordinates as the detector's 45°/135° pass:
//   "ncc": Σ(h−h̄)(b−b̄) / sqrt(Σ(h−h̄)² Σ(b−b̄)²), in [−1, 1], 0 on a flat patch (Eqs. 8–9 with
//          the means removed: neither the amplitude nor the level of the light matters);
//   "mf":  Σ h·b / Σ|h|, the filter output y of Eq. 17, gray levels.
// Floating point, like the angle stage. Allocation-free after construction; ops() counts the
// operations for the simulated clock (a bilinear tap costs 10, each candidate 40 more).
#pragma once

#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "holdsite/image.hpp"

namespace holdsite {

struct Holdsite;

enum class RescoreScore : std::uint8_t { NCC = 0, MF = 1 };
RescoreScore rescore_score_from_string(const std::string& name);  // throws ConfigError
const char* to_string(RescoreScore s);

// Filters a bin's candidates are scored by at most (the part types of a mixed bin).
constexpr std::size_t kMaxRescoreFilters = 4;

// A filter file written by `holdsite design-filter` / `holdsite train` (JSON, format
// "holdsite-filter", version 1; python/holdsite/design.py documents it).
struct FilterFile {
  std::string path, part;
  RescoreScore score = RescoreScore::NCC;
  int W = 0, Lm = 0, Lp = 0;  // the designed PJ window, pixels
  int rows = 0, cols = 0;     // of the template
  std::vector<double> templ;  // h, rows × cols, row-major
};

// Reads and checks a filter file; throws ConfigError naming the file and what was expected.
FilterFile read_filter_file(const std::string& path);

// [rescore] of cell.toml (what each key means: the key table in src/control/config.cpp).
struct RescoreConfig {
  // "designed" (the default): filters designed from the part and hand models for `parts`,
  // rendered at start-up at each camera's calibrated scale (holdsite/vision/design.hpp);
  // "none": no rescoring, the PJ order goes to the arm; anything else: a filter file's path.
  std::string filter = "designed";
  std::vector<std::string> parts = {"connecting_rod"};  // the part types in the bins (designed)
  int candidates = 10;
  std::optional<RescoreScore> score;  // empty: the filter file's, ncc for designed ("file" in cell.toml)
  bool pj_sizes = false;
  double jaw_clearance = 10.0;  // mm; the jaw check on a depth camera (Rescorer::set_jaw_check)
  double section_length = 50.0;  // mm; the section check on a depth camera (Rescorer::set_section_check)
  double section_drop = 8.0;     // mm
  // Both tools: the jaws' candidates are also scored by the filters of the bin's parts the jaws
  // cannot close on (designed for the narrowest jaws that can), and one that looks more like such a
  // part than like any the jaws hold is left to the cup (VisionTask::kVetoedScore, Cycle::next_site).
  bool veto_wide = true;
  FilterFile file;     // loaded by the config parser (parse_controller_config)
  bool enabled() const { return filter != "none"; }
  bool designed() const { return filter == "designed"; }
  void validate() const;        // throws ConfigError
};

class Rescorer {
 public:
  Rescorer() = default;  // disabled
  Rescorer(const std::vector<double>& templ, int rows, int cols, RescoreScore score);
  bool enabled() const { return rows_ > 0; }
  int rows() const { return rows_; }
  int cols() const { return cols_; }
  RescoreScore kind() const { return kind_; }
  // On a height image (a depth camera's): a candidate where either jaw band of the template's
  // window (W × Lm beside the plus band Lp, centred in rows × cols) rises to less than
  // `min_clearance` (image units) below the plus band's mean scores 2 less, so it ranks after
  // every clear one (NCC lies in [−1, 1]): a finger would land on what is there. 0: off.
  // Throws ConfigError if the window does not fit the template.
  void set_jaw_check(int W, int Lm, int Lp, double min_clearance);
  double jaw_min_clearance() const { return jaw_min_; }
  // On a height image: a candidate whose section does not go on straight for `half_rows` rows
  // either way of its centre (along the section: a rod's shaft does, the side of its end ring
  // turns away within a finger's width) scores 2 less: some row's mean over the plus band's
  // columns falls more than `max_drop` (image units) below the plus band's mean over the jaw
  // window's W rows. Needs the jaw window (set_jaw_check first, any clearance); 0 rows: off.
  // Throws ConfigError on a bad input.
  void set_section_check(int half_rows, double max_drop);
  int section_half_rows() const { return section_half_; }

  // Score of the candidate at input pixel (x, y), closing direction angle_deg. Never throws.
  // The 16-bit form reads a height image (a depth camera's, h = 65535 − d).
  double score(Gray8View image, double x, double y, double angle_deg);
  double score(Gray16View image, double x, double y, double angle_deg);
  // Stable re-ranking by score, best first; rank = 1..n. Insertion sort: n is small and bounded.
  static void rerank(Holdsite* sites, int n);
  std::uint64_t ops() const { return ops_; }

 private:
  int rows_ = 0, cols_ = 0;
  RescoreScore kind_ = RescoreScore::NCC;
  std::vector<double> h_;  // NCC: mean removed
  double h_norm_ = 0.0;    // NCC: sqrt Σ(h−h̄)²; MF: Σ|h|
  std::vector<double> patch_;
  std::uint64_t ops_ = 0;
  int jaw_r0_ = 0, jaw_W_ = 0, jaw_c0_ = 0, jaw_Lm_ = 0, jaw_Lp_ = 0;  // the window in the template
  double jaw_min_ = 0.0;
  int section_half_ = 0;
  double section_drop_ = 0.0;
  bool jaws_clear() const;
  template <typename View>
  double score_view(const View& image, double x, double y, double angle_deg);
  template <typename View>
  bool section_continues(const View& image, double x, double y, double c, double s);
};

}  // namespace holdsite
