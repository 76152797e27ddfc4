// Image files (PNG, PGM, ... through OpenCV's imgcodecs) and holdsite overlays.
#pragma once

#include <cstdint>
#include <stdexcept>
#include <string>
#include <vector>

#include "holdsite/image.hpp"
#include "holdsite/vision/holdsite.hpp"
#include "holdsite/vision/pj_filter.hpp"

namespace holdsite {

class ImageFileError : public std::runtime_error {
 public:
  explicit ImageFileError(const std::string& what) : std::runtime_error(what) {}
};

struct OwnedImage {
  int width = 0, height = 0, channels = 0;
  int bytes_per_sample = 1;          // 1 (8-bit) or 2 (16-bit)
  std::vector<std::uint8_t> bytes;   // row-major, channels interleaved (BGR order for colour)
};

// Reads any file OpenCV can decode, unchanged (bit depth and channels kept).
// Throws ImageFileError naming the path when it cannot.
OwnedImage read_image(const std::string& path);
// Writes 8- or 16-bit, 1- or 3-channel data; throws ImageFileError naming the path on failure.
void write_image(const std::string& path, const OwnedImage& image);

// Draws the jaws of each holdsite on an 8-bit gray image and returns a 3-channel image:
// two jaw bars of length W across the closing direction, at the centres of the minus bands,
// joined by a line through the holdsite, and the rank beside it. Strongest in red.
OwnedImage draw_overlay(Gray8View gray, const Holdsite* holdsites, int count, const PJWindow& window,
                        int scale_up = 4);

}  // namespace holdsite
