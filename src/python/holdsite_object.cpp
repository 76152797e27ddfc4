#include "holdsite_object.hpp"

#include <structmember.h>

#include <cstddef>
#include <cstdio>
#include <new>

namespace py = pybind11;

namespace holdsite::py_detail {

namespace {

PyTypeObject* g_type = nullptr;

#define HS_MEMBER(name, kind, doc) \
  {const_cast<char*>(#name), kind, static_cast<Py_ssize_t>(offsetof(HoldsiteObject, value) + offsetof(Holdsite, name)), READONLY, const_cast<char*>(doc)}

// bool is one byte here, which is what T_BOOL reads.
static_assert(sizeof(bool) == sizeof(char), "T_BOOL reads a char");

PyMemberDef members[] = {
    HS_MEMBER(x, T_INT, "column, input pixels"),
    HS_MEMBER(y, T_INT, "row, input pixels"),
    HS_MEMBER(cx, T_DOUBLE, "centre refined across the part (rank='clearance'), column, input pixels"),
    HS_MEMBER(cy, T_DOUBLE, "centre refined across the part (rank='clearance'), row, input pixels"),
    HS_MEMBER(angle_deg, T_DOUBLE, "closing direction in [0, 180), from +x towards +y"),
    HS_MEMBER(magnitude, T_DOUBLE, "M = R0 + R90 (clipped): gray levels (8-bit input), mm (16-bit depth)"),
    HS_MEMBER(rank, T_INT, "1 = strongest"),
    HS_MEMBER(ambiguous, T_BOOL, "paper estimate: sign could not be resolved"),
    HS_MEMBER(r0, T_DOUBLE, "unclipped 0° response: plus band mean - minus bands' mean, gray levels"),
    HS_MEMBER(r90, T_DOUBLE, "unclipped 90° response, gray levels"),
    HS_MEMBER(r45, T_DOUBLE, "unclipped 45° response, gray levels (the paper and steerable estimates)"),
    HS_MEMBER(r135, T_DOUBLE, "unclipped 135° response, gray levels (the paper and steerable estimates)"),
    HS_MEMBER(angle_paper, T_DOUBLE, "the paper's 4-filter estimate, degrees"),
    HS_MEMBER(angle_steerable, T_DOUBLE, "the steerable estimate, degrees"),
    HS_MEMBER(angle_harmonic, T_DOUBLE, "the harmonic estimate, degrees"),
    HS_MEMBER(plus, T_DOUBLE, "plus band mean at angle_deg, gray levels"),
    HS_MEMBER(jaw_neg, T_DOUBLE, "minus band mean on the u < 0 side at angle_deg, gray levels"),
    HS_MEMBER(jaw_pos, T_DOUBLE, "minus band mean on the u > 0 side at angle_deg, gray levels"),
    HS_MEMBER(clearance, T_DOUBLE, "1 - max(jaw_neg, jaw_pos) / plus: higher is freer"),
    HS_MEMBER(footprint_checked, T_BOOL, "whether the finger footprints were checked (Detector.set_footprint)"),
    HS_MEMBER(finger_room, T_DOUBLE,
              "mm from the fingertips' depth down to the highest point under either finger footprint (< 0: blocked)"),
    HS_MEMBER(score, T_DOUBLE, "rescoring stage's score (0 if it did not run)"),
    HS_MEMBER(pj_rank, T_INT, "rank the PJ filter gave it before rescoring (0: not rescored)"),
    {nullptr, 0, 0, 0, nullptr},
};

#undef HS_MEMBER

const Holdsite& value_of(PyObject* self) { return reinterpret_cast<HoldsiteObject*>(self)->value; }

PyObject* holdsite_repr(PyObject* self) {
  const Holdsite& h = value_of(self);
  char buf[160];
  std::snprintf(buf, sizeof buf, "Holdsite(rank=%d, x=%d, y=%d, angle_deg=%.2f, magnitude=%.3f)", h.rank, h.x, h.y,
                h.angle_deg, h.magnitude);
  return PyUnicode_FromString(buf);
}

PyObject* holdsite_to_dict(PyObject* self, PyObject* /*unused*/) {
  try {
    const Holdsite& h = value_of(self);
    py::dict d;
    d["x"] = h.x;
    d["y"] = h.y;
    d["angle_deg"] = h.angle_deg;
    d["magnitude"] = h.magnitude;
    d["rank"] = h.rank;
    d["cx"] = h.cx;
    d["cy"] = h.cy;
    d["clearance"] = h.clearance;
    if (h.footprint_checked) d["finger_room"] = h.finger_room;
    if (h.pj_rank > 0) d["score"] = h.score, d["pj_rank"] = h.pj_rank;
    return d.release().ptr();
  } catch (py::error_already_set& e) {
    e.restore();
    return nullptr;
  }
}

// Pickling (a Dask task that returns holdsites, copy.copy): the fields in the order of `members`,
// read and written through the table itself, rebuilt by _core._holdsite_from_fields.
constexpr std::size_t kFields = sizeof(members) / sizeof(members[0]) - 1;  // less the sentinel

PyObject* holdsite_reduce(PyObject* self, PyObject* /*unused*/) {
  try {
    py::tuple fields(kFields);
    for (std::size_t i = 0; i < kFields; ++i) {
      PyObject* v = PyMember_GetOne(reinterpret_cast<const char*>(self), &members[i]);
      if (!v) throw py::error_already_set();
      PyTuple_SET_ITEM(fields.ptr(), static_cast<Py_ssize_t>(i), v);
    }
    py::object rebuild = py::module_::import("holdsite._core").attr("_holdsite_from_fields");
    return py::make_tuple(rebuild, py::make_tuple(fields)).release().ptr();
  } catch (py::error_already_set& e) {
    e.restore();
    return nullptr;
  }
}

PyMethodDef methods[] = {
    {"__reduce__", holdsite_reduce, METH_NOARGS, "pickle support: the fields, rebuilt by _core._holdsite_from_fields"},
    {"to_dict", holdsite_to_dict, METH_NOARGS,
     "The fields a message or a log carries: x, y, angle_deg, magnitude, rank, cx, cy, clearance; finger_room when the "
     "footprints were checked; score and pj_rank when rescoring ran."},
    {nullptr, nullptr, 0, nullptr},
};

void holdsite_dealloc(PyObject* self) {
  PyTypeObject* tp = Py_TYPE(self);
  tp->tp_free(self);
  Py_DECREF(tp);  // a heap type's instances own a reference to it
}

PyObject* holdsite_new(PyTypeObject*, PyObject*, PyObject*) {
  PyErr_SetString(PyExc_TypeError, "holdsite.Holdsite objects come from detect(); they cannot be made directly");
  return nullptr;
}

}  // namespace

PyTypeObject* holdsite_type() { return g_type; }

PyObject* new_holdsite_object(const Holdsite& h) {
  // PyObject_New: one allocation, no zeroing and no GC tracking (the object holds no references).
  HoldsiteObject* o = PyObject_New(HoldsiteObject, g_type);
  if (!o) return nullptr;
  new (&o->value) Holdsite(h);
  return reinterpret_cast<PyObject*>(o);
}

void init_holdsite_type(py::module_& m) {
  PyType_Slot slots[] = {
      {Py_tp_doc, const_cast<char*>("One detected holdsite (input-pixel position, jaw angle, magnitude, rank).")},
      {Py_tp_members, members},
      {Py_tp_methods, methods},
      {Py_tp_repr, reinterpret_cast<void*>(holdsite_repr)},
      {Py_tp_dealloc, reinterpret_cast<void*>(holdsite_dealloc)},
      {Py_tp_new, reinterpret_cast<void*>(holdsite_new)},
      {0, nullptr},
  };
  PyType_Spec spec{"holdsite._core.Holdsite", static_cast<int>(sizeof(HoldsiteObject)), 0,
                   Py_TPFLAGS_DEFAULT | Py_TPFLAGS_IMMUTABLETYPE, slots};
  PyObject* t = PyType_FromSpec(&spec);
  if (!t) throw py::error_already_set();
  g_type = reinterpret_cast<PyTypeObject*>(t);
  m.add_object("Holdsite", py::reinterpret_borrow<py::object>(t));  // the module keeps g_type alive
  m.def("_holdsite_from_fields", [](const py::tuple& f) {
    if (f.size() != kFields)
      throw py::value_error("_holdsite_from_fields: expected the " + std::to_string(kFields) + " fields of Holdsite.__reduce__, got " +
                            std::to_string(f.size()));
    Holdsite h;
    for (std::size_t i = 0; i < kFields; ++i) {
      // The table's offsets are into HoldsiteObject; this writes a bare Holdsite.
      char* at = reinterpret_cast<char*>(&h) + (members[i].offset - static_cast<Py_ssize_t>(offsetof(HoldsiteObject, value)));
      switch (members[i].type) {
        case T_INT: *reinterpret_cast<int*>(at) = f[i].cast<int>(); break;
        case T_DOUBLE: *reinterpret_cast<double*>(at) = f[i].cast<double>(); break;
        default: *reinterpret_cast<bool*>(at) = f[i].cast<bool>(); break;  // T_BOOL
      }
    }
    return h;
  }, py::arg("fields"), "A Holdsite from the fields Holdsite.__reduce__ gives (pickling).");
}

}  // namespace holdsite::py_detail
