// A non-owning view of a 2-D image in row-major order.
//
// Positions are (x = column, y = row) everywhere in holdsite; `stride` is the distance between
// rows in elements (not bytes), so a view can describe a window of a larger buffer.
#pragma once

#include <cstddef>
#include <cstdint>

namespace holdsite {

template <typename T>
struct ImageView {
  const T* data = nullptr;
  int width = 0;
  int height = 0;
  std::ptrdiff_t stride = 0;  // elements between the starts of consecutive rows

  ImageView() = default;
  ImageView(const T* d, int w, int h, std::ptrdiff_t s) : data(d), width(w), height(h), stride(s) {}
  ImageView(const T* d, int w, int h) : ImageView(d, w, h, w) {}

  const T* row(int y) const { return data + static_cast<std::ptrdiff_t>(y) * stride; }
  T at(int x, int y) const { return row(y)[x]; }
  bool empty() const { return data == nullptr || width <= 0 || height <= 0; }
};

using Gray8View = ImageView<std::uint8_t>;
using Gray16View = ImageView<std::uint16_t>;

}  // namespace holdsite
