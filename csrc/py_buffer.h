// Shared by the extensions' plain CPython entry points (csrc/hsmm_kernel.cc, csrc/dtw.cc).
#pragma once

#define PY_SSIZE_T_CLEAN
#include <Python.h>

#include <string>

namespace hsmmgmr {

// A C-contiguous float64 buffer of exactly n values (writable if asked) into *view; false with a
// ValueError naming `what` otherwise (nothing to release then).
inline bool GetF64(PyObject* obj, Py_ssize_t n, bool writable, const char* what,
                   Py_buffer* view) {
  const int flags = PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | (writable ? PyBUF_WRITABLE : 0);
  if (PyObject_GetBuffer(obj, view, flags) < 0) {  // name the argument, keep the reason
    PyObject *type, *value, *tb;
    PyErr_Fetch(&type, &value, &tb);
    PyObject* why = value != nullptr ? PyObject_Str(value) : nullptr;
    PyErr_Format(PyExc_ValueError, "%s: expected a C-contiguous%s float64 buffer of %zd values (%s)",
                 what, writable ? " writable" : "", n,
                 why != nullptr ? PyUnicode_AsUTF8(why) : "no buffer");
    Py_XDECREF(why);
    Py_XDECREF(type);
    Py_XDECREF(value);
    Py_XDECREF(tb);
    return false;
  }
  const bool ok = view->itemsize == 8 && view->format != nullptr &&
                  std::string(view->format) == "d" && view->len == n * 8;
  if (!ok) {
    PyErr_Format(PyExc_ValueError, "%s: expected a C-contiguous float64 buffer of %zd values",
                 what, n);
    PyBuffer_Release(view);
    return false;
  }
  return true;
}

}  // namespace hsmmgmr
