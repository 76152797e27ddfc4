// The rescoring filter designed from the part and hand models (paper Section V and its
// conclusion), computed where the controller starts: the holdsite pattern P of a part's graspable
// section with the jaws' regions left free, rendered through the image model of
// holdsite/models.hpp, the PJ window sized from it, and the template h⁽⁰⁾ = IDFT[P / (1 + δ)]
// (Eq. 15). python/holdsite/design.py is its NumPy twin (`holdsite design-filter`), checked
// against it by tests/experiments/test_designed_default.py.
//
// Pattern frame: columns along the jaws' closing direction, rows across it, as rescore.hpp's.
// Not allocation-free: start-up only.
#pragma once

#include <string>
#include <vector>

#include "holdsite/models.hpp"

namespace holdsite {

// What a design starts from, in metres and pixels.
struct DesignGeometry {
  models::PartSection section = models::kConnectingRod;
  double opening = 0.028;  // the jaws' gap when open for a grasp ([arm] open_width), m
  double finger_thickness = models::kFingerThickness, finger_width = models::kFingerWidth;  // m
  double m_per_px = 0.0;   // the image scale at the working plane (the calibration's)
  double gain = models::kGain, cos_exponent = models::kCosExponent, c_w = models::kCw;
  double blur_sigma_px = models::kBlurSigma128;  // at this design's scale (m_per_px)
  // The numbers of `part` under a hand opened to `opening`, at `m_per_px` on an image of
  // `image_size` pixels. Throws ConfigError for an unknown part, a scale that is not positive or
  // an opening narrower than the section.
  static DesignGeometry of(const std::string& part, double opening, double m_per_px, int image_size);
};

struct DesignedFilter {
  std::string part;
  double m_per_px = 0.0;
  double rendered_width_px = 0.0;  // the section's width at half height, as rendered
  int W = 0, Lm = 0, Lp = 0;       // the PJ window, pixels
  int rows = 0, cols = 0;          // of the pattern and the template: W + 2·pad, Lp + 2·Lm + 2·pad
  std::vector<double> pattern;     // P, gray levels, row-major
  std::vector<double> templ;       // h⁽⁰⁾: P with its DC term halved
};

// P on rows × cols: the section across the columns, lying on the pile; everything else the
// surface one section height lower. Eqs. 11-12 per sub-pixel sample (`supersample` per pixel),
// box-averaged, then the Gaussian defocus across the section.
std::vector<double> render_pattern(const DesignGeometry& g, int rows, int cols, int supersample = 8);
// Width at half height between a profile's lowest and highest values, pixels (linear
// interpolation at both crossings); 0 for a flat profile.
double profile_fwhm(const std::vector<double>& profile);
// (W, Lm, Lp) from the rendered width: Lp the nearest odd, the minus bands out to a finger's
// outer face when open, W a finger's width (odd), both rounded up.
void pj_window_from(const DesignGeometry& g, double plus_width_px, int& W, int& Lm, int& Lp);
// The whole design: the probe profile's width, the window, P on the window plus `pad`, h⁽⁰⁾.
DesignedFilter design_filter(const DesignGeometry& g, int pad = 1);

}  // namespace holdsite
