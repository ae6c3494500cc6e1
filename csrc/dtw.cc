// Dynamic time warping (hsmmgmr.metrics.dtw_path): the accumulated-cost recursion and the
// backtrack of hsmmgmr/metrics.py, compiled. Every operation is the one the numpy version does,
// in the same order (channel sums, cumulative sums and running minima left to right), so both
// give the same path (tested); this file only removes numpy's per-row call overhead.
//
// path(a, N, b, M, C) -> bytes of 2 L int64: ia (L) then ib (L), from (0, 0) to (N-1, M-1).

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "py_buffer.h"

namespace {

using hsmmgmr::GetF64;

constexpr double kInf = std::numeric_limits<double>::infinity();

// acc (N, M) row-major: the accumulated cost, as hsmmgmr.metrics._accumulate computes it.
void Accumulate(const double* a, const double* b, int64_t N, int64_t M, int64_t C,
                std::vector<double>* acc_out) {
  std::vector<double>& acc = *acc_out;
  acc.assign(N * M, 0.0);
  std::vector<double> cost(M);
  for (int64_t i = 0; i < N; ++i) {
    const double* ai = a + i * C;
    for (int64_t j = 0; j < M; ++j) {
      const double* bj = b + j * C;
      double d = ai[0] - bj[0];
      double sq = d * d;
      for (int64_t c = 1; c < C; ++c) {
        d = ai[c] - bj[c];
        sq += d * d;
      }
      cost[j] = std::sqrt(sq);
    }
    double* row = &acc[i * M];
    if (i == 0) {
      double cs = 0.0;
      for (int64_t j = 0; j < M; ++j) row[j] = cs = (j == 0 ? cost[0] : cs + cost[j]);
      continue;
    }
    const double* prev = &acc[(i - 1) * M];
    double cs = 0.0, run = 0.0;
    for (int64_t j = 0; j < M; ++j) {
      cs = j == 0 ? cost[0] : cs + cost[j];
      const double dg = j > 0 ? prev[j - 1] : kInf;
      double best = std::min(prev[j], dg);
      best += cost[j];
      const double v = best - cs;
      run = j == 0 ? v : std::min(run, v);
      row[j] = run + cs;
    }
  }
}

PyObject* Path(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 5) {
    PyErr_SetString(PyExc_TypeError, "path(a, N, b, M, C)");
    return nullptr;
  }
  const long long N = PyLong_AsLongLong(args[1]), M = PyLong_AsLongLong(args[3]),
                  C = PyLong_AsLongLong(args[4]);
  if (PyErr_Occurred()) return nullptr;
  if (N < 1 || M < 1 || C < 1) {
    PyErr_SetString(PyExc_ValueError, "path: N, M and C must be >= 1");
    return nullptr;
  }
  Py_buffer va, vb;
  if (!GetF64(args[0], N * C, false, "a", &va)) return nullptr;
  if (!GetF64(args[2], M * C, false, "b", &vb)) {
    PyBuffer_Release(&va);
    return nullptr;
  }
  std::vector<double> acc;
  std::vector<int64_t> ia, ib;
  Py_BEGIN_ALLOW_THREADS;
  Accumulate(static_cast<const double*>(va.buf), static_cast<const double*>(vb.buf), N, M, C,
             &acc);
  int64_t i = N - 1, j = M - 1;
  ia.reserve(N + M);
  ib.reserve(N + M);
  ia.push_back(i);
  ib.push_back(j);
  while (i > 0 || j > 0) {
    if (i == 0) {
      --j;
    } else if (j == 0) {
      --i;
    } else {
      // the first of (diagonal, vertical, horizontal) with the least cost
      const double d = acc[(i - 1) * M + j - 1], u = acc[(i - 1) * M + j],
                   h = acc[i * M + j - 1];
      if (d <= u && d <= h) {
        --i;
        --j;
      } else if (u <= h) {
        --i;
      } else {
        --j;
      }
    }
    ia.push_back(i);
    ib.push_back(j);
  }
  Py_END_ALLOW_THREADS;
  PyBuffer_Release(&va);
  PyBuffer_Release(&vb);
  const size_t L = ia.size();
  std::vector<int64_t> out(2 * L);
  for (size_t k = 0; k < L; ++k) {
    out[k] = ia[L - 1 - k];
    out[L + k] = ib[L - 1 - k];
  }
  return PyBytes_FromStringAndSize(reinterpret_cast<const char*>(out.data()),
                                   static_cast<Py_ssize_t>(out.size() * sizeof(int64_t)));
}

PyMethodDef kMethods[] = {
    {"path", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(Path)), METH_FASTCALL,
     "path(a, N, b, M, C) -> bytes of int64 ia then ib"},
    {nullptr, nullptr, 0, nullptr}};

struct PyModuleDef kModule = {PyModuleDef_HEAD_INIT, "_dtw",
                              "Compiled dynamic time warping (hsmmgmr.metrics).", -1, kMethods};

}  // namespace

PyMODINIT_FUNC PyInit__dtw(void) { return PyModule_Create(&kModule); }
