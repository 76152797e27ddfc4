// Holdsite orientation from PJ filters at 0°, 45°, 90° and 135° (the paper's Eqs. 18–19).
//
// The 45° and 135° filters are applied only at the selected peaks, by direct summation over
// rotated coordinates with bilinear reads (the paper's "brute force" pass). Sample (u, v) of the
// window, u along the closing direction and v across it, is read at
//     (x, y) = (cx, cy) + u·(cos θ, sin θ) + v·(−sin θ, cos θ),
// θ measured from +x towards +y (image rows point down). Reads outside the image take the
// nearest edge pixel (clamp to edge). Bilinear weights are Q16 integers, fixed once per angle at
// configuration; since peaks lie on integer pixels the fractional offsets are the same at every
// peak, so each tap is precomputed — and since the filter is linear, the taps' weights (±band
// weight × bilinear weight) are summed per pixel offset once, leaving a sparse integer kernel of
// one multiply-add per pixel touched. The sum is an integer numerator in Q16 (65536 × the
// numerator units of pj_filter.hpp).
//
// Angle estimates, all in degrees in [0, 180):
//  - paper (4 filters): from the 0/90 pair a = ±atan(√(R90/R0)); from the 45/135 pair
//    a = 45° ± atan(√(R135/R45)). The pair whose responses are more balanced (min/max nearer 1)
//    gives the angle, the other pair picks the sign. Responses are clipped at 0. When the two
//    responses of the sign-picking pair are equal (both clipped to 0, typically) the sign
//    cannot be told: 0/90 deciding keeps a in [0, 90], 45/135 deciding keeps 45° − b, and
//    `ambiguous` is set. A pair whose responses are both 0 is the least balanced, so the other
//    pair decides.
//  - steerable: ½·atan2(R45 − R135, R0 − R90) from the unclipped responses. Exact for filters
//    whose angular spectrum holds harmonics 0 and 1 only (cos 2θ), approximate for box filters.
//  - two_filter: a = atan(√(R90/R0)) in [0, 90] (the paper's test 1; sign unresolved).
//  - harmonic (default): ½·atan2(S, C) with C, S the image against the filter's own second
//    angular harmonic, f1(r)·cos 2ψ and f1(r)·sin 2ψ (HarmonicPJ). The steerable estimate is this
//    formula with the box's higher harmonics (cos 6ψ, cos 10ψ, ...) left in; they alias into the
//    four samples and cause its error (on a bar it is a sin 8α ripple whose sign changes with the
//    bar's width, so no fixed correction removes it). The projection is exactly steerable, so for
//    any pattern symmetric about its axis (a bar of any width, on or off its centre line) the
//    estimate is the axis up to pixel sampling.
#pragma once

#include <cstdint>
#include <vector>

#include "holdsite/image.hpp"
#include "holdsite/vision/pj_filter.hpp"

namespace holdsite {

enum class AngleMethod { Paper, Steerable, Harmonic };

class RotatedPJ {
 public:
  RotatedPJ() = default;
  RotatedPJ(const PJWindow& window, double angle_deg);  // allocates the tap table

  // Q16 numerator at an integer centre (cx, cy). Never allocates.
  template <typename T>
  std::int64_t numerator_q16(ImageView<T> image, int cx, int cy) const;
  // Operations one evaluation costs (a multiply and an add per kernel entry).
  std::uint64_t ops() const { return 2ull * kernel_.size(); }
  double angle_deg() const { return angle_deg_; }

 private:
  struct Entry {
    int dx, dy;          // pixel offset from the centre
    std::int64_t weight; // Q16: Σ over taps reading this pixel of (2·Lm or −Lp) × bilinear weight
  };
  std::vector<Entry> kernel_;
  PJWindow window_;
  double angle_deg_ = 0.0;
  int reach_ = 0;  // max |offset| + 1: beyond this from every edge no clamping is needed
};

// The PJ window's second angular harmonic as two dense kernels. In polar coordinates about the
// window centre (ψ from the closing direction) the box weights w(r, ψ) (+1/(W·Lp) on the plus
// band, −1/(2·W·Lm) on the minus bands, the continuous boxes the pixel sums integrate) have the
// harmonic f1(r) = (1/π)∫ w(r, ψ)·cos 2ψ dψ, in closed form from the arcs of the circle of radius
// r inside each band. Kc = f1(r)·cos 2ψ and Ks = f1(r)·sin 2ψ, averaged over each pixel's area
// (4 × 4 points, as the camera averages the scene), in the image frame. Float kernels, one
// multiply-add per pixel and kernel; reads beyond the image clamp to the edge.
class HarmonicPJ {
 public:
  HarmonicPJ() = default;
  explicit HarmonicPJ(const PJWindow& window);  // allocates the kernels

  // C = Σ I·Kc and S = Σ I·Ks at the integer centre (cx, cy). Never allocates. Near an edge a
  // large kernel copies into this object's buffers: one caller at a time (as for the Detector
  // that owns it).
  template <typename T>
  void components(ImageView<T> image, int cx, int cy, double& c, double& s) const;
  // Operations one evaluation costs (a multiply and an add per kernel entry, two kernels).
  std::uint64_t ops() const { return 4ull * static_cast<std::uint64_t>(taps_); }
  int radius() const { return radius_; }
  // f1(r) of the window, gray-level weights per unit area (the closed form above).
  static double profile(const PJWindow& window, double r);

 private:
  int radius_ = 0;   // kernel spans [−radius, radius]² pixel offsets
  int pitch_ = 0;    // floats per kernel row (2·radius + 1 rounded up to 8)
  int taps_ = 0;     // non-zero entries
  std::vector<float> kc_, ks_;
  // Per kernel row, the entries outside which both kernels are zero (the square's corners lie
  // beyond the corner radius): columns [col_lo, col_hi) and the same rounded out to whole
  // 8-float blocks. Skipping a zero tap adds nothing, so the sums are the same to the bit.
  std::vector<int> col_lo_, col_hi_, block_lo_, block_hi_;
  // Near an edge, kernels of more than kSerialRadius (the default window's 19 × 19 among those
  // within it) copy the clamped square into these (side × pitch, made at configuration) and take
  // the interior's vector sums; smaller ones keep the in-order double sum, so that the default
  // configuration's angles stay the same to the bit.
  static constexpr int kSerialRadius = 9;
  mutable std::vector<std::uint8_t> patch8_;
  mutable std::vector<std::uint16_t> patch16_;
  template <typename T>
  T* patch() const;
};

struct AngleEstimate {
  double angle_deg = 0.0;
  bool ambiguous = false;  // the sign could not be resolved (see above)
};

// r0..r135 in any common unit (they are only compared and divided).
AngleEstimate paper_angle(double r0, double r90, double r45, double r135);
double steerable_angle(double r0, double r90, double r45, double r135);
double two_filter_angle(double r0, double r90);
double harmonic_angle(double c, double s);  // ½·atan2(S, C) in [0, 180)

const char* to_string(AngleMethod m);
AngleMethod angle_method_from_string(const char* name);  // throws ConfigError naming the choices

}  // namespace holdsite
