#include "holdsite/mf/matched_filter.hpp"

#include <cmath>
#include <limits>
#include <opencv2/core.hpp>
#include <string>

#include "holdsite/error.hpp"

namespace holdsite {

MatchedFilter::MatchedFilter(const std::vector<double>& pattern, int pw, int ph, int image_w, int image_h)
    : pattern_(pattern), pw_(pw), ph_(ph), iw_(image_w), ih_(image_h) {
  if (pw < 1 || ph < 1 || static_cast<std::size_t>(pw) * static_cast<std::size_t>(ph) != pattern.size())
    throw ConfigError("pattern must be a non-empty 2-D array (got " + std::to_string(ph) + "x" + std::to_string(pw) + ")");
  if (image_w < pw || image_h < ph)
    throw ConfigError("image of " + std::to_string(image_w) + "x" + std::to_string(image_h) +
                      " pixels is smaller than the pattern (" + std::to_string(pw) + "x" + std::to_string(ph) + ")");
  for (double v : pattern)
    if (!std::isfinite(v)) throw ConfigError("pattern contains NaN or infinite values");
  dft_w_ = cv::getOptimalDFTSize(image_w + pw - 1);
  dft_h_ = cv::getOptimalDFTSize(image_h + ph - 1);
  for (double v : pattern) pattern_energy_ += v * v;
  if (!(pattern_energy_ > 0.0)) throw ConfigError("pattern is all zeros");
  work_.assign(static_cast<std::size_t>(dft_w_) * dft_h_ * 2, 0.0);
  out_real_.assign(static_cast<std::size_t>(dft_w_) * dft_h_, 0.0);
  sq_integral_.assign(static_cast<std::size_t>(iw_ + 1) * (ih_ + 1), 0.0);
  rebuild();
}

void MatchedFilter::set_noise_psd(const std::vector<double>& psd) {
  if (psd.size() != static_cast<std::size_t>(dft_w_) * dft_h_)
    throw ConfigError("noise_psd must have the DFT shape (" + std::to_string(dft_h_) + ", " + std::to_string(dft_w_) +
                      "), got " + std::to_string(psd.size()) + " values");
  for (double v : psd)
    if (!(v > 0.0) || !std::isfinite(v)) throw ConfigError("noise_psd values must be finite and > 0");
  psd_ = psd;
  rebuild();
}

void MatchedFilter::rebuild() {
  cv::Mat p = cv::Mat::zeros(dft_h_, dft_w_, CV_64F);
  for (int y = 0; y < ph_; ++y)
    for (int x = 0; x < pw_; ++x) p.at<double>(y, x) = pattern_[static_cast<std::size_t>(y) * pw_ + x];
  cv::Mat P;
  cv::dft(p, P, cv::DFT_COMPLEX_OUTPUT);
  h_.assign(static_cast<std::size_t>(dft_w_) * dft_h_ * 2, 0.0);
  for (int y = 0; y < dft_h_; ++y)
    for (int x = 0; x < dft_w_; ++x) {
      const cv::Vec2d c = P.at<cv::Vec2d>(y, x);
      const double w = psd_.empty() ? 1.0 : psd_[static_cast<std::size_t>(y) * dft_w_ + x];
      const std::size_t k = (static_cast<std::size_t>(y) * dft_w_ + x) * 2;
      h_[k] = c[0] / w;       // conj(P) / W
      h_[k + 1] = -c[1] / w;
    }
}

std::vector<std::complex<double>> MatchedFilter::transfer() const {
  std::vector<std::complex<double>> out(static_cast<std::size_t>(dft_w_) * dft_h_);
  for (std::size_t i = 0; i < out.size(); ++i) out[i] = {h_[2 * i], h_[2 * i + 1]};
  return out;
}

template <typename T>
bool MatchedFilter::apply(ImageView<T> image, MFNormalization norm, float* out) {
  if (image.empty() || image.width != iw_ || image.height != ih_) return false;
  cv::Mat f(dft_h_, dft_w_, CV_64F, out_real_.data());
  f.setTo(0.0);
  for (int y = 0; y < ih_; ++y)
    for (int x = 0; x < iw_; ++x) f.at<double>(y, x) = image.row(y)[x];
  cv::Mat F(dft_h_, dft_w_, CV_64FC2, work_.data());
  cv::dft(f, F, cv::DFT_COMPLEX_OUTPUT);
  const cv::Mat H(dft_h_, dft_w_, CV_64FC2, h_.data());
  cv::mulSpectrums(F, H, F, 0, false);
  cv::Mat g(dft_h_, dft_w_, CV_64F, out_real_.data());
  cv::dft(F, g, cv::DFT_INVERSE | cv::DFT_SCALE | cv::DFT_REAL_OUTPUT);

  if (norm == MFNormalization::NCC) {
    for (int y = 0; y < ih_; ++y) {
      double run = 0.0;
      for (int x = 0; x < iw_; ++x) {
        const double v = image.row(y)[x];
        run += v * v;
        sq_integral_[static_cast<std::size_t>(y + 1) * (iw_ + 1) + x + 1] =
            sq_integral_[static_cast<std::size_t>(y) * (iw_ + 1) + x + 1] + run;
      }
    }
  }
  const float nan = std::numeric_limits<float>::quiet_NaN();
  const int cx = (pw_ - 1) / 2, cy = (ph_ - 1) / 2;
  for (int y = 0; y < ih_; ++y)
    for (int x = 0; x < iw_; ++x) {
      const int x0 = x - cx, y0 = y - cy;  // the window's top-left corner
      float* o = out + static_cast<std::size_t>(y) * iw_ + x;
      if (x0 < 0 || y0 < 0 || x0 + pw_ > iw_ || y0 + ph_ > ih_) {
        *o = nan;
        continue;
      }
      double v = g.at<double>(y0, x0);
      if (norm == MFNormalization::NCC) {
        const auto I = [&](int yy, int xx) { return sq_integral_[static_cast<std::size_t>(yy) * (iw_ + 1) + xx]; };
        const double e = I(y0 + ph_, x0 + pw_) - I(y0, x0 + pw_) - I(y0 + ph_, x0) + I(y0, x0);
        v = e > 0.0 ? v / std::sqrt(e * pattern_energy_) : 0.0;
      }
      *o = static_cast<float>(v);
    }
  return true;
}

template bool MatchedFilter::apply<std::uint8_t>(Gray8View, MFNormalization, float*);
template bool MatchedFilter::apply<std::uint16_t>(Gray16View, MFNormalization, float*);

}  // namespace holdsite
