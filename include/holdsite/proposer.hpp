// A vision strategy the executive can run in bounded slices: the PJ Detector, or one of the
// baselines the picking statistics compare it with (baselines.hpp). Same contract as the
// Detector: configured once, then begin()/step() allocate nothing and never throw.
#pragma once

#include <cstdint>

#include "holdsite/failure_memory.hpp"
#include "holdsite/image.hpp"

namespace holdsite {

struct Holdsite;

// Why `image` cannot be analysed by a stage configured for width × height, or nullptr if it can.
// One check for every proposer, so they refuse the same frames with the same words.
template <typename T>
inline const char* frame_error(const ImageView<T>& image, int width, int height) {
  if (image.empty()) return "image is empty";
  if (image.width != width || image.height != height)
    return "image size differs from the size the vision stage was configured for";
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
};

}  // namespace holdsite
