// Helpers shared by the binding files: checked, copy-free access to NumPy images.
#pragma once

#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>

#include <string>

#include "holdsite/image.hpp"
#include "holdsite_object.hpp"

namespace holdsite::py_detail {

namespace py = pybind11;

// Describes an array's dtype and shape for error messages.
inline std::string describe(const py::array& a) {
  std::string shape = "(";
  for (py::ssize_t i = 0; i < a.ndim(); ++i) shape += (i ? ", " : "") + std::to_string(a.shape(i));
  if (a.ndim() == 1) shape += ",";
  shape += ")";
  return "dtype " + std::string(py::str(a.dtype())) + ", shape " + shape;
}

// Validates `obj` as a 2-D, C-contiguous uint8 or uint16 image and returns it as an array
// without copying. `name` is the argument's name in messages. Throws ValueError/TypeError.
inline py::array checked_image(const py::handle& obj, const char* name = "image") {
  if (!py::isinstance<py::array>(obj))
    throw py::type_error(std::string(name) + " must be a NumPy array (2-D uint8 or uint16), got " +
                         std::string(py::str(py::type::of(obj).attr("__name__"))));
  py::array a = py::reinterpret_borrow<py::array>(obj);
  const bool u8 = a.dtype().is(py::dtype::of<std::uint8_t>());
  const bool u16 = a.dtype().is(py::dtype::of<std::uint16_t>());
  if (a.ndim() == 3 && (a.shape(2) == 3 || a.shape(2) == 4))
    throw py::value_error(std::string(name) + " has " + std::to_string(a.shape(2)) + " channels (" + describe(a) +
                          "): expected a single-channel gray or depth image of shape (rows, cols)");
  if (a.ndim() != 2) throw py::value_error(std::string(name) + " must be 2-D (rows, cols), got " + describe(a));
  if (!u8 && !u16)
    throw py::value_error(std::string(name) + " must have dtype uint8 (gray) or uint16 (depth), got " + describe(a) +
                          (a.dtype().kind() == 'f' ? "; convert float depth with holdsite.depth_to_uint16()" : ""));
  if (a.size() == 0) throw py::value_error(std::string(name) + " is empty (" + describe(a) + ")");
  if (!(a.flags() & py::array::c_style))
    throw py::value_error(std::string(name) + " must be C-contiguous (" + describe(a) +
                          " is a strided view); pass numpy.ascontiguousarray(" + name + ")");
  return a;
}

inline bool is_u16(const py::array& a) { return a.dtype().is(py::dtype::of<std::uint16_t>()); }

template <typename T>
ImageView<T> view_of(const py::array& a) {
  return ImageView<T>(static_cast<const T*>(a.data()), static_cast<int>(a.shape(1)), static_cast<int>(a.shape(0)));
}

}  // namespace holdsite::py_detail
