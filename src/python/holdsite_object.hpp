// holdsite.Holdsite: a plain CPython type that holds a Holdsite by value, and the pybind11
// caster that converts to and from it.
//
// Why not py::class_: a pybind11 instance costs about 0.5 µs to make (a heap copy of the value,
// a holder, an entry in pybind11's instance registry), which made a 128² detect() with five
// holdsites take 2.6 µs longer from Python than in C++ (issue 16 asks for 3 µs in all). This
// object is one allocation and a copy; its fields are read through member descriptors only
// when Python asks for them.
//
// Every binding file sees this caster through common.hpp, so Holdsite never reaches pybind11's
// generic class machinery (mixing the two in one module would break the one-definition rule).
#pragma once

#include <pybind11/pybind11.h>

#include "holdsite/vision/holdsite.hpp"

namespace holdsite::py_detail {

struct HoldsiteObject {
  PyObject_HEAD
  Holdsite value;
};

// The type, made by init_holdsite_type (vision_bindings.cpp) before anything is cast.
PyTypeObject* holdsite_type();
void init_holdsite_type(pybind11::module_& m);

// A new reference to a Holdsite object holding a copy of `h`; nullptr with a Python error set
// when out of memory.
PyObject* new_holdsite_object(const Holdsite& h);

}  // namespace holdsite::py_detail

namespace pybind11::detail {

template <>
struct type_caster<holdsite::Holdsite> {
  PYBIND11_TYPE_CASTER(holdsite::Holdsite, const_name("Holdsite"));

  bool load(handle src, bool /*convert*/) {
    if (!src || !PyObject_TypeCheck(src.ptr(), holdsite::py_detail::holdsite_type())) return false;
    value = reinterpret_cast<holdsite::py_detail::HoldsiteObject*>(src.ptr())->value;
    return true;
  }

  static handle cast(const holdsite::Holdsite& h, return_value_policy /*policy*/, handle /*parent*/) {
    PyObject* o = holdsite::py_detail::new_holdsite_object(h);
    if (!o) throw error_already_set();
    return o;
  }
};

}  // namespace pybind11::detail
