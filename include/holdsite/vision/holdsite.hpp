// A holdsite: where and at which angle the two-finger hand may close on a part. The type every
// layer shares (proposers, rescoring, failure memory users, the arm, io, bindings).
#pragma once

namespace holdsite {

struct Holdsite {
  int x = 0, y = 0;         // input pixels (x = column, y = row): the grid cell of the peak
  // Centre refined across the part (rank = clearance; see Detector::refine), input pixels; the
  // arm aims here. Equal to x, y under rank = magnitude.
  double cx = 0.0, cy = 0.0;
  double angle_deg = 0.0;   // closing direction, [0, 180), from +x towards +y
  double magnitude = 0.0;   // M = R0 + R90 (clipped), gray levels
  int rank = 0;             // 1 = strongest
  bool ambiguous = false;   // paper method only: sign unresolved (orientation.hpp)
  // Unclipped responses in gray levels (mean of plus band − mean of minus bands).
  double r0 = 0.0, r90 = 0.0, r45 = 0.0, r135 = 0.0;
  // The estimates. detect() fills the selected method's and what it needs (harmonic: r0, r90
  // and angle_harmonic; paper, steerable: the four responses and both of their estimates);
  // measure() fills all.
  double angle_paper = 0.0, angle_steerable = 0.0;
  double angle_harmonic = 0.0;
  // Band means at angle_deg, gray levels: the plus band and the minus (jaw) bands at u < 0 and
  // u > 0, u along the closing direction (orientation.hpp's sample convention).
  double plus = 0.0, jaw_neg = 0.0, jaw_pos = 0.0;
  double clearance = 0.0;   // 1 − max(jaw_neg, jaw_pos) / plus (−1 if plus <= 0): higher is freer
  // The finger footprints' check (Detector::set_footprint): how far the highest point under either
  // finger lies below the fingertips' depth, mm on a height image, gray levels below the
  // fingertips' brightness on intensity (< 0: a finger lands on it; then clearance is 2 less).
  // Meaningful only when footprint_checked.
  bool footprint_checked = false;
  double finger_room = 0.0;
  // Rescoring stage (rescore.hpp), when it ran: the matched filter's score and the PJ rank.
  double score = 0.0;
  int pj_rank = 0;
};

}  // namespace holdsite
