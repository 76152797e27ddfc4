// The general matched filter of the paper's Section III: H = k · P* / W (Eq. 7), applied in the
// Fourier domain (OpenCV's DFT), with k either constant or the local normalisation that makes
// the response independent of the image's amplitude (Eqs. 8–9).
//
// Geometry: the pattern p is ph × pw with its centre at ((pw−1)/2, (ph−1)/2); the response at an
// image pixel is that of the pattern centred there, defined where the pattern fits inside the
// image (NaN elsewhere). Both are zero-padded to a DFT size of at least image + pattern − 1, so
// no response wraps around.
//
// Normalisation. "none": g = IDFT(F · P* / W) (with W ≡ 1 this is the cross-correlation
// Σ p·f). "ncc": g = Σ p·f / sqrt(Σ p² · Σ f²) over the window, in [−1, 1]. Eq. 8 as printed
// divides by Σ f² without the square root; that is not amplitude-invariant (doubling f halves
// the response), contrary to what the text says it is for, so we use the Cauchy–Schwarz form.
// With a non-white W the "ncc" normalisation applies to the whitened response.
//
// Unlike the PJ pipeline this stage is not allocation-free: OpenCV's DFT takes scratch memory.
// It is a re-scoring and experiment tool, applied to a few images, not the per-frame detector.
#pragma once

#include <complex>
#include <vector>

#include "holdsite/image.hpp"

namespace holdsite {

enum class MFNormalization { None, NCC };

class MatchedFilter {
 public:
  // pattern: ph × pw, row-major. Allocates all buffers; throws ConfigError on bad sizes.
  MatchedFilter(const std::vector<double>& pattern, int pw, int ph, int image_w, int image_h);

  int dft_width() const { return dft_w_; }
  int dft_height() const { return dft_h_; }
  // Noise power spectrum W on the DFT grid (dft_height × dft_width, row-major, DC at (0, 0)),
  // every value > 0. Replaces the white default (W ≡ 1). Throws ConfigError.
  void set_noise_psd(const std::vector<double>& psd);
  // The frequency response H = P* / W on the DFT grid (complex), for inspection and plots.
  std::vector<std::complex<double>> transfer() const;

  // out: image_h × image_w floats. Returns false (and does nothing) on a size mismatch.
  template <typename T>
  bool apply(ImageView<T> image, MFNormalization norm, float* out);

 private:
  void rebuild();
  std::vector<double> pattern_;
  int pw_, ph_, iw_, ih_, dft_w_, dft_h_;
  double pattern_energy_ = 0.0;
  std::vector<double> psd_;       // empty: white
  std::vector<double> h_;         // H as interleaved complex (dft_h × dft_w × 2)
  std::vector<double> work_;      // padded image, then its spectrum (complex)
  std::vector<double> out_real_;  // inverse transform
  std::vector<double> sq_integral_;  // integral of f², (ih+1) × (iw+1)
};

}  // namespace holdsite
