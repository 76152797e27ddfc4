#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <cstring>
#include <string>
#include <vector>

#include "common.hpp"
#include "holdsite/io/image_io.hpp"

namespace py = pybind11;
using namespace holdsite;

void init_io(py::module_& m) {
  py::register_exception<ImageFileError>(m, "ImageFileError", PyExc_ValueError);

  m.def("read_image", [](const std::string& path) {
    OwnedImage img;
    {
      py::gil_scoped_release release;
      img = read_image(path);
    }
    std::vector<py::ssize_t> shape{img.height, img.width};
    if (img.channels > 1) shape.push_back(img.channels);
    py::array out = img.bytes_per_sample == 2 ? py::array(py::dtype::of<std::uint16_t>(), shape)
                                              : py::array(py::dtype::of<std::uint8_t>(), shape);
    std::memcpy(out.mutable_data(), img.bytes.data(), img.bytes.size());
    return out;
  }, py::arg("path"), "Reads an image file unchanged: (rows, cols) or (rows, cols, channels BGR), uint8 or uint16.");

  m.def("write_image", [](const std::string& path, py::array a) {
    const bool u8 = a.dtype().is(py::dtype::of<std::uint8_t>());
    const bool u16 = a.dtype().is(py::dtype::of<std::uint16_t>());
    if (!u8 && !u16) throw py::value_error("write_image: array must be uint8 or uint16, got " + py_detail::describe(a));
    if (!(a.ndim() == 2 || (a.ndim() == 3 && (a.shape(2) == 3 || a.shape(2) == 1))))
      throw py::value_error("write_image: array must be (rows, cols) or (rows, cols, 3), got " + py_detail::describe(a));
    if (a.size() == 0) throw py::value_error("write_image: array is empty");
    py::array c = py::array::ensure(a, py::array::c_style);
    OwnedImage img;
    img.height = static_cast<int>(c.shape(0));
    img.width = static_cast<int>(c.shape(1));
    img.channels = c.ndim() == 3 ? static_cast<int>(c.shape(2)) : 1;
    img.bytes_per_sample = u16 ? 2 : 1;
    img.bytes.resize(static_cast<std::size_t>(c.nbytes()));
    std::memcpy(img.bytes.data(), c.data(), img.bytes.size());
    py::gil_scoped_release release;
    write_image(path, img);
  }, py::arg("path"), py::arg("image"), "Writes uint8/uint16 gray or BGR data (format from the extension).");

  m.def("draw_overlay", [](const py::handle& obj, std::vector<Holdsite> hs, int W, int Lm, int Lp, int scale, bool rank_by_order) {
    if (rank_by_order)
      for (std::size_t i = 0; i < hs.size(); ++i) hs[i].rank = static_cast<int>(i) + 1;
    py::array a = py_detail::checked_image(obj);
    if (py_detail::is_u16(a)) throw py::value_error("draw_overlay: image must be uint8 (convert depth first)");
    const PJWindow win{W, Lm, Lp};
    win.validate();
    OwnedImage img = draw_overlay(py_detail::view_of<std::uint8_t>(a), hs.data(), static_cast<int>(hs.size()), win, scale);
    py::array out(py::dtype::of<std::uint8_t>(), std::vector<py::ssize_t>{img.height, img.width, 3});
    std::memcpy(out.mutable_data(), img.bytes.data(), img.bytes.size());
    return out;
  }, py::arg("image"), py::arg("holdsites"), py::arg("W"), py::arg("Lm"), py::arg("Lp"), py::arg("scale") = 4,
     py::arg("rank_by_order") = false,
     "BGR uint8 picture of the jaws at each holdsite, enlarged `scale` times (rank_by_order: label them 1, 2, ... "
     "in list order, e.g. after rescoring).");
}
