#include "holdsite/io/image_io.hpp"

#include <cstring>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

namespace holdsite {

OwnedImage read_image(const std::string& path) {
  cv::Mat m;
  try {
    m = cv::imread(path, cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    throw ImageFileError(path + ": cannot be decoded as an image (" + e.what() + ")");
  }
  if (m.empty()) throw ImageFileError(path + ": not a readable image file (expected PNG, PGM or another format OpenCV decodes)");
  const int depth = m.depth();
  if (depth != CV_8U && depth != CV_16U)
    throw ImageFileError(path + ": unsupported sample type (expected 8- or 16-bit unsigned samples)");
  OwnedImage out;
  out.width = m.cols;
  out.height = m.rows;
  out.channels = m.channels();
  out.bytes_per_sample = depth == CV_8U ? 1 : 2;
  const std::size_t row_bytes = static_cast<std::size_t>(m.cols) * m.elemSize();
  out.bytes.resize(row_bytes * static_cast<std::size_t>(m.rows));
  for (int y = 0; y < m.rows; ++y) std::memcpy(out.bytes.data() + y * row_bytes, m.ptr(y), row_bytes);
  return out;
}

void write_image(const std::string& path, const OwnedImage& image) {
  const int depth = image.bytes_per_sample == 2 ? CV_16U : CV_8U;
  const cv::Mat m(image.height, image.width, CV_MAKETYPE(depth, image.channels),
                  const_cast<std::uint8_t*>(image.bytes.data()));
  bool ok = false;
  try {
    ok = cv::imwrite(path, m);
  } catch (const cv::Exception& e) {
    throw ImageFileError(path + ": cannot write image (" + e.what() + ")");
  }
  if (!ok) throw ImageFileError(path + ": cannot write image (unknown extension or unwritable path)");
}

}  // namespace holdsite
