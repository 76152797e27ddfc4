// A vision strategy the executive can run in bounded slices: the PJ Detector, or one of the
// baselines the picking statistics compare it with (baselines.hpp). Same contract as the
// Detector: configured once, then begin()/step() allocate nothing and never throw.
#pragma once

#include <cstdint>
#include <memory>
#include <string>

#include "holdsite/vision/failure_memory.hpp"
#include "holdsite/image.hpp"

namespace holdsite {

struct Holdsite;
struct DetectorConfig;

// Why `image` cannot be analysed by a stage configured for width × height, or nullptr if it can.
// One check for every proposer, so they refuse the same frames with the same words.
template <typename T>
inline const char* frame_error(const ImageView<T>& image, int width, int height) {
  if (image.empty()) return "image is empty";
  if (image.width != width || image.height != height)
    return "image size differs from the size the vision stage was configured for";
  return nullptr;
}

// Why a frame of the right size is still no picture of a bin, or nullptr if it may be one: a
// camera that is dark or covered (no contrast at all) or over-exposed (most pixels clipped at
// white) gives peaks that are noise. A real frame has sensor noise and illumination fall-off, so
// its range is never below a few gray levels.
inline const char* frame_content_error(const Gray8View& image) {
  if (image.empty()) return "image is empty";
  int lo = 255, hi = 0;
  long white = 0;
  for (int y = 0; y < image.height; ++y) {
    const std::uint8_t* r = image.row(y);
    for (int x = 0; x < image.width; ++x) {
      lo = r[x] < lo ? r[x] : lo;
      hi = r[x] > hi ? r[x] : hi;
      white += r[x] == 255;
    }
  }
  if (2 * white > static_cast<long>(image.width) * image.height) return "image is saturated (more than half the pixels at 255)";
  if (hi - lo < 4) return "image is blank (no contrast: every pixel within 3 gray levels)";
  return nullptr;
}

class Proposer {
 public:
  virtual ~Proposer() = default;
  // Starts a frame; false (and error()) on a size mismatch or a null image.
  virtual bool begin(Gray8View image, FailureMemory* memory) = 0;
  // One bounded slice; false when the frame is finished.
  virtual bool step() = 0;
  virtual int count() const = 0;  // holdsites of the finished frame, strongest first; 0: empty bin
  virtual const Holdsite& holdsite(int i) const = 0;
  virtual std::uint64_t ops() const = 0;  // operations of the current frame
  virtual const char* name() const = 0;
  virtual const char* error() const = 0;
  // Whether the finished frame shows parts though none was proposed (every site a remembered
  // failure, or refused by the proposer's own tests): then the bin is not empty. By default a
  // frame shows parts exactly when it has holdsites.
  virtual bool sees_parts() const { return count() > 0; }
};

// The vision strategies ([detector] method): the PJ Detector, the vacuum cup's proposer
// (cup_proposer.hpp), or the baselines of baselines.hpp.
enum class ProposerMethod : std::uint8_t { Pj = 0, Blind = 1, Brightest = 2, Cup = 3 };
const char* to_string(ProposerMethod m);  // "pj", "blind", "brightest", "cup"
// Throws ConfigError naming the choices.
ProposerMethod proposer_method_from_string(const std::string& name);

// The one place a method becomes a proposer: for width × height frames, configured by `config`
// (the baselines take its S, D and window, the cup its S, D, stride and cup); `seed` drives the blind baseline only.
std::unique_ptr<Proposer> make_proposer(ProposerMethod method, const DetectorConfig& config, int width, int height,
                                        std::uint64_t seed = 1);

}  // namespace holdsite
