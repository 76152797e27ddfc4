#include "holdsite/vision/design.hpp"

#include <algorithm>
#include <cmath>

#include "holdsite/error.hpp"

namespace holdsite {

namespace {
int odd_nearest(double x) { return std::max(1, 2 * static_cast<int>(std::floor((x - 1) / 2 + 0.5)) + 1); }
int odd_cover(double x) {
  const int n = std::max(1, static_cast<int>(std::ceil(x - 1e-9)));
  return n % 2 ? n : n + 1;
}
std::string mm(double m) { return std::to_string(static_cast<int>(std::lround(m * 1e3))) + " mm"; }
}  // namespace

DesignGeometry DesignGeometry::of(const std::string& part, double opening, double m_per_px, int image_size, bool height) {
  const models::PartSection* s = models::find_part(part);
  if (!s) {
    std::string known;
    for (const models::PartSection* p : models::kParts) known += std::string(known.empty() ? "" : ", ") + p->name;
    throw ConfigError("unknown part type \"" + part + "\"; expected one of " + known);
  }
  if (!(m_per_px > 0) || !std::isfinite(m_per_px)) throw ConfigError("the design needs a positive image scale, got " + std::to_string(m_per_px) + " m/px");
  if (image_size < 16) throw ConfigError("the design needs an image of at least 16 pixels");
  if (!(opening >= s->width))
    throw ConfigError("the hand's opening " + mm(opening) + " is narrower than the " + part + "'s " + mm(s->width) + " section");
  DesignGeometry g;
  g.section = *s;
  g.opening = opening;
  g.m_per_px = m_per_px;
  g.height = height;
  // The depth sensor samples the surface at each pixel (sim/render.cpp, depth_sensor): no defocus.
  g.blur_sigma_px = height ? 0.0 : models::kBlurSigmaM / m_per_px;
  return g;
}

std::vector<double> render_pattern(const DesignGeometry& g, int rows, int cols, int supersample) {
  const double s = g.m_per_px;
  const int pad = static_cast<int>(std::ceil(4 * g.blur_sigma_px)) + 2;
  const int n = cols + 2 * pad, ss = supersample;
  const double half = g.section.width / 2, c = g.section.reflectance, k = g.cos_exponent;
  const double free = g.height ? 0.0 : 255.0 * g.gain * c * std::exp(-3.0 * g.section.height / g.c_w);
  std::vector<double> prof(static_cast<std::size_t>(n), 0.0);
  for (int i = 0; i < n * ss; ++i) {
    const double u = ((i + 0.5) / ss - n / 2.0) * s;  // m along the closing direction
    double v = free;
    if (std::abs(u) <= half) {
      double depth = 0, cosa = 1;
      if (g.section.shape == models::SectionShape::Round) {
        // A cylinder seen from above: its surface falls away from the crest as a circle.
        const double z = std::sqrt(std::max(0.0, half * half - u * u));
        depth = half - z, cosa = z / half;
      }
      v = g.height ? 1e3 * (g.section.height - depth) : 255.0 * g.gain * c * std::pow(cosa, k) * std::exp(-3.0 * depth / g.c_w);
    }
    prof[static_cast<std::size_t>(i / ss)] += v / ss;
  }
  const double sigma = g.blur_sigma_px;
  if (sigma > 0.05) {
    const int rad = std::max(1, static_cast<int>(std::ceil(3 * sigma)));
    std::vector<double> w(static_cast<std::size_t>(2 * rad + 1));
    double sum = 0;
    for (int j = -rad; j <= rad; ++j) sum += w[static_cast<std::size_t>(j + rad)] = std::exp(-0.5 * (j / sigma) * (j / sigma));
    std::vector<double> out(prof.size(), 0.0);
    for (int i = 0; i < n; ++i)
      for (int j = -rad; j <= rad; ++j) {
        const int q = std::clamp(i + j, 0, n - 1);  // the edge value beyond the ends
        out[static_cast<std::size_t>(i)] += prof[static_cast<std::size_t>(q)] * w[static_cast<std::size_t>(j + rad)] / sum;
      }
    prof.swap(out);
  }
  // The section runs along the rows, so every row is the same profile.
  std::vector<double> P(static_cast<std::size_t>(rows) * cols);
  for (int r = 0; r < rows; ++r)
    for (int j = 0; j < cols; ++j) P[static_cast<std::size_t>(r) * cols + j] = prof[static_cast<std::size_t>(j + pad)];
  return P;
}

double profile_fwhm(const std::vector<double>& p) {
  if (p.empty()) return 0.0;
  const double lo = *std::min_element(p.begin(), p.end()), hi = *std::max_element(p.begin(), p.end());
  if (!(hi - lo > 0)) return 0.0;
  const double h = (lo + hi) / 2;
  std::size_t i0 = p.size(), i1 = 0;
  for (std::size_t i = 0; i < p.size(); ++i)
    if (p[i] >= h) i0 = std::min(i0, i), i1 = i;
  const double left = i0 > 0 ? i0 - (p[i0] - h) / (p[i0] - p[i0 - 1]) : static_cast<double>(i0);
  const double right = i1 + 1 < p.size() ? i1 + (p[i1] - h) / (p[i1] - p[i1 + 1]) : static_cast<double>(i1);
  return right - left;
}

void pj_window_from(const DesignGeometry& g, double plus_width_px, int& W, int& Lm, int& Lp) {
  const double s = g.m_per_px;
  Lp = odd_nearest(plus_width_px);
  // A jaw region left partly outside the window is not checked free: round the bands up.
  const double outer = (g.opening / 2 + g.finger_thickness) / s;
  Lm = std::max(1, static_cast<int>(std::ceil(outer - Lp / 2.0 - 1e-9)));
  W = odd_cover(g.finger_width / s);
}

DesignedFilter design_filter(const DesignGeometry& g, int pad) {
  if (pad < 0 || pad > 20) throw ConfigError("design pad must be in 0..20, got " + std::to_string(pad));
  DesignedFilter f;
  f.part = g.section.name;
  f.m_per_px = g.m_per_px;
  // A wide profile first, to measure the section's rendered width.
  const int probe_cols = 4 * static_cast<int>(std::ceil(g.section.width / g.m_per_px)) + 9;
  if (probe_cols > 4096) throw ConfigError("the design's image scale is too fine (" + std::to_string(g.m_per_px) + " m/px)");
  f.rendered_width_px = profile_fwhm(render_pattern(g, 1, probe_cols));
  pj_window_from(g, f.rendered_width_px, f.W, f.Lm, f.Lp);
  f.rows = f.W + 2 * pad;
  f.cols = f.Lp + 2 * f.Lm + 2 * pad;
  if (f.rows > 255 || f.cols > 255) throw ConfigError("the designed pattern of " + f.part + " is larger than 255 × 255 pixels");
  f.pattern = render_pattern(g, f.rows, f.cols);
  // Eq. 15: halving the DFT's DC term takes half the mean off every pixel.
  double mean = 0;
  for (double v : f.pattern) mean += v;
  mean /= static_cast<double>(f.pattern.size());
  f.templ = f.pattern;
  for (double& v : f.templ) v -= mean / 2;
  return f;
}

}  // namespace holdsite
