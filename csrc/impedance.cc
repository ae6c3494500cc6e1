// The impedance control law of eq. (22) and the 1 kHz stretch of a rollout between two policy
// or log ticks (hsmmgmr/robots/controller.py: gain_torque; hsmmgmr/robots/rollout.py:
// _simulate), compiled. Plain CPython entry points, no dependency: MuJoCo's mj_step1/mj_step2
// are called through the addresses that hsmmgmr/robots/_fastloop.py reads from the libmujoco
// that the mujoco package has already loaded, on the model and data pointers of its MjModel
// and MjData (their `_address`), so no MuJoCo header or library is needed to build this file.
//
//   gain_torque(G, err, h, lo, hi, out)          out = clip(G err + h, lo, hi), G (n, 2n)
//   hold(m, d, step1, step2, steps, q_cmd, dq_step, dq_cmd, G, lo, hi,
//        qpos, qvel, bias, applied, ev, obj_adr, trigger_depth, time, dt)
//       `steps` physics steps of: first-order hold q_cmd += dq_step, mj_step1, eq. (22) with
//       h = MuJoCo's bias forces into qfrc_applied[:n], mj_step2, and the button's events
//       (ev = [max depth, triggered 0/1, trigger time]; obj_adr < 0: no button).
//
// GainTorque is the one compiled implementation of eq. (22): the controller's `apply` (every
// step of the Python loop) and the stretch here both call it. Its product sums over j in
// order, without fused multiply-adds (-ffp-contract=off).

#include <algorithm>
#include <cstdint>

#include "py_buffer.h"

namespace {

using hsmmgmr::GetF64;

constexpr int64_t kMaxN = 64;  // joints; the stretch keeps its error vector on the stack

// tau = clip(G err + h, lo, hi); G (n, 2n) row-major, err (2n).
void GainTorque(const double* G, const double* err, const double* h, const double* lo,
                const double* hi, int64_t n, double* tau) {
  const int64_t m = 2 * n;
  for (int64_t i = 0; i < n; ++i) {
    const double* g = G + i * m;
    double s = g[0] * err[0];
    for (int64_t j = 1; j < m; ++j) s += g[j] * err[j];
    s += h[i];
    s = std::min(s, hi[i]);
    tau[i] = std::max(s, lo[i]);
  }
}

// Buffers released at scope exit.
struct Views {
  Py_buffer v[16];
  int n = 0;
  ~Views() {
    for (int i = 0; i < n; ++i) PyBuffer_Release(&v[i]);
  }
  // exactly `len` float64 values
  const double* In(PyObject* o, Py_ssize_t len, const char* what) {
    if (!GetF64(o, len, false, what, &v[n])) return nullptr;
    return static_cast<const double*>(v[n++].buf);
  }
  double* Out(PyObject* o, Py_ssize_t len, const char* what) {
    if (!GetF64(o, len, true, what, &v[n])) return nullptr;
    return static_cast<double*>(v[n++].buf);
  }
  // at least `len` float64 values (MuJoCo's state arrays hold more than the arm's joints)
  double* AtLeast(PyObject* o, Py_ssize_t len, const char* what) {
    Py_buffer* b = &v[n];
    if (PyObject_GetBuffer(o, b, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT | PyBUF_WRITABLE) < 0) {
      PyErr_Format(PyExc_ValueError, "%s: expected a writable C-contiguous float64 buffer", what);
      return nullptr;
    }
    ++n;
    if (b->itemsize != 8 || b->format == nullptr || std::string(b->format) != "d" ||
        b->len < len * 8) {
      PyErr_Format(PyExc_ValueError, "%s: expected a writable C-contiguous float64 buffer "
                   "of at least %zd values", what, len);
      return nullptr;
    }
    return static_cast<double*>(b->buf);
  }
};

bool CheckN(Py_ssize_t n) {
  if (n < 1 || n > kMaxN) {
    PyErr_Format(PyExc_ValueError, "number of joints must be in [1, %d], got %zd",
                 static_cast<int>(kMaxN), n);
    return false;
  }
  return true;
}

// gain_torque(G (n, 2n), err (2n), h (n), lo (n), hi (n), out (n)); n = len(h)
PyObject* PyGainTorque(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 6) {
    PyErr_SetString(PyExc_TypeError, "gain_torque(G, err, h, lo, hi, out) takes 6 arguments");
    return nullptr;
  }
  Views vw;
  const Py_ssize_t n = PyObject_Length(args[2]);  // joints; the buffers are checked below
  if (n < 0) return nullptr;
  if (n < 1) {
    PyErr_SetString(PyExc_ValueError, "gain_torque: h must hold at least one joint");
    return nullptr;
  }
  const double* G = vw.In(args[0], 2 * n * n, "G");
  const double* err = G ? vw.In(args[1], 2 * n, "err") : nullptr;
  const double* h = err ? vw.In(args[2], n, "h") : nullptr;
  const double* lo = h ? vw.In(args[3], n, "lo") : nullptr;
  const double* hi = lo ? vw.In(args[4], n, "hi") : nullptr;
  double* out = hi ? vw.Out(args[5], n, "out") : nullptr;
  if (out == nullptr) return nullptr;
  GainTorque(G, err, h, lo, hi, n, out);
  Py_RETURN_NONE;
}

using StepFn = void (*)(const void*, void*);

// hold(m, d, step1, step2, steps, q_cmd, dq_step, dq_cmd, G, lo, hi, qpos, qvel, bias,
//      applied, ev, obj_adr, trigger_depth, time, dt); n = len(q_cmd)
PyObject* PyHold(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 20) {
    PyErr_SetString(PyExc_TypeError, "hold(...) takes 20 arguments");
    return nullptr;
  }
  void* addr[4];
  for (int i = 0; i < 4; ++i) {
    addr[i] = PyLong_AsVoidPtr(args[i]);
    if (PyErr_Occurred()) return nullptr;
    if (addr[i] == nullptr) {
      PyErr_SetString(PyExc_ValueError, "hold: null MuJoCo model, data or function address");
      return nullptr;
    }
  }
  const long long steps = PyLong_AsLongLong(args[4]);
  const long long obj_adr = PyLong_AsLongLong(args[16]);
  const double trigger_depth = PyFloat_AsDouble(args[17]);
  double time = PyFloat_AsDouble(args[18]);
  const double dt = PyFloat_AsDouble(args[19]);
  if (PyErr_Occurred()) return nullptr;
  Views vw;
  const Py_ssize_t n = PyObject_Length(args[5]);  // joints; the buffers are checked below
  if (n < 0) return nullptr;
  if (!CheckN(n)) return nullptr;
  double* q_cmd = vw.Out(args[5], n, "q_cmd");
  const double* dq_step = q_cmd ? vw.In(args[6], n, "dq_step") : nullptr;
  const double* dq_cmd = dq_step ? vw.In(args[7], n, "dq_cmd") : nullptr;
  const double* G = dq_cmd ? vw.In(args[8], 2 * n * n, "G") : nullptr;
  const double* lo = G ? vw.In(args[9], n, "lo") : nullptr;
  const double* hi = lo ? vw.In(args[10], n, "hi") : nullptr;
  const Py_ssize_t nq = std::max<Py_ssize_t>(n, obj_adr + 1);
  const double* qpos = hi ? vw.AtLeast(args[11], nq, "qpos") : nullptr;
  const double* qvel = qpos ? vw.AtLeast(args[12], n, "qvel") : nullptr;
  const double* bias = qvel ? vw.AtLeast(args[13], n, "qfrc_bias") : nullptr;
  double* applied = bias ? vw.AtLeast(args[14], n, "qfrc_applied") : nullptr;
  double* ev = applied ? vw.Out(args[15], 3, "ev") : nullptr;
  if (ev == nullptr) return nullptr;
  const StepFn step1 = reinterpret_cast<StepFn>(addr[2]);
  const StepFn step2 = reinterpret_cast<StepFn>(addr[3]);
  const void* m = addr[0];
  void* d = addr[1];
  double err[2 * kMaxN];
  try {
    for (long long s = 0; s < steps; ++s) {
      for (Py_ssize_t i = 0; i < n; ++i) q_cmd[i] += dq_step[i];
      step1(m, d);  // M(q) and the bias forces at this state
      for (Py_ssize_t i = 0; i < n; ++i) {
        err[i] = q_cmd[i] - qpos[i];
        err[n + i] = dq_cmd[i] - qvel[i];
      }
      GainTorque(G, err, bias, lo, hi, n, applied);
      step2(m, d);
      time += dt;  // as mj_step2 advances d->time: the same sum, the same bits
      if (obj_adr >= 0) {  // Scene.update_events of the button
        const double depth = qpos[obj_adr];
        if (depth > ev[0]) ev[0] = depth;
        if (ev[1] == 0.0 && depth >= trigger_depth) {
          ev[1] = 1.0;
          ev[2] = time;
        }
      }
    }
  } catch (...) {  // MuJoCo's error handler of the Python bindings throws
    PyErr_SetString(PyExc_RuntimeError, "MuJoCo raised an error inside the compiled 1 kHz loop");
    return nullptr;
  }
  Py_RETURN_NONE;
}

PyMethodDef kMethods[] = {
    {"gain_torque", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(PyGainTorque)),
     METH_FASTCALL, "out = clip(G err + h, lo, hi): eq. (22)"},
    {"hold", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(PyHold)), METH_FASTCALL,
     "physics steps between two ticks with eq. (22) in the loop"},
    {nullptr, nullptr, 0, nullptr}};

struct PyModuleDef kModule = {PyModuleDef_HEAD_INIT, "_impedance",
                              "Compiled eq. (22) and 1 kHz rollout stretch", -1, kMethods};

}  // namespace

PyMODINIT_FUNC PyInit__impedance(void) { return PyModule_Create(&kModule); }
