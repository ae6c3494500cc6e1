// Fused CPU kernels of the explicit-duration HSMM (docs/method.md sections 3-4), called from
// JAX through XLA's FFI (hsmmgmr/models/_ffi.py registers them; hsmmgmr/models/_hsmm_ops.py
// holds the pure-JAX reference of the same recursions and the notation used here).
//
// Two custom calls, one per pass, each over a batch of demonstrations:
//
//   hsmmgmr_hsmm_forward   logb (..., M, T, K), init (..., K), trans (..., K, K),
//                          hazard (..., Dm, K), cont (..., Dm-1, K)
//                       -> alpha (..., M, T, K), ell (..., M, T), occ (..., M, T, K)
//   hsmmgmr_hsmm_backward  logb (..., M, T, K), lengths (..., M) int32, alpha (..., M, T, K),
//                          ell (..., M, T), init (..., K), trans (..., K, K), pmf (..., Dm, K)
//                       -> logL (..., M), gamma (..., M, T, K), u0 (..., M, K),
//                          xi_raw (..., M, K, K), dur (..., M, 3, K)
//
// "..." are leading batch dimensions (jax.vmap with vmap_method="broadcast_all" adds them to
// every operand); M is the explicit demonstration axis. Everything is float64.
//
// The recursions are the per-step ones of _hsmm_ops.py (buffer F of shape (Dm, K) forward,
// H backward): O(K Dm) state per demonstration, O(K (K + Dm)) work per step, no (T, K, Dm)
// tensor. Per state the buffer is a ring (see Ring below): a step multiplies all of a state's
// entries by one factor, which is kept aside as a lazy scale, and reads the live window once
// for its dot products with fixed duration tables (`omp simd` reductions, -fopenmp-simd: no
// OpenMP runtime); it writes one entry. The normalisations are those of the JAX kernels: the
// forward by c_t every step, the backward by (an upper bound of) the buffer's maximum, folded
// into the next step's emission factor.

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <thread>
#include <vector>

#if defined(__SSE2__) || defined(_M_X64)
#include <xmmintrin.h>
#define HSMMGMR_MXCSR 1
#endif

#include "xla/ffi/api/ffi.h"

#include "py_buffer.h"

namespace ffi = xla::ffi;

namespace {

constexpr double kClip = 700.0;  // as _CLIP in _hsmm_ops.py: exp(700) ~ 1e304 stays finite
constexpr double kInf = std::numeric_limits<double>::infinity();

// Threads of one batch call (hsmmgmr.models.set_num_threads; 1 by default): the demonstrations
// are split into contiguous blocks, one per thread. Each demonstration's recursion is the same
// sequential loop whatever the split, into its own output rows: the same bits for any count.
std::atomic<int> g_threads{1};

int KernelThreads(int64_t n) {
  return static_cast<int>(std::max<int64_t>(1, std::min<int64_t>(g_threads.load(), n)));
}

// run(m0, m1) over the blocks [k M / nt, (k + 1) M / nt) of 0..M-1, block 0 on this thread.
template <class F>
void OverBlocks(int64_t M, int nt, const F& run) {
  std::vector<std::thread> pool;
  for (int k = 1; k < nt; ++k) pool.emplace_back(run, k * M / nt, (k + 1) * M / nt);
  run(0, M / nt);
  for (auto& th : pool) th.join();
}

// Every entry point computes with subnormals flushed to zero (FTZ and DAZ on x86), the mode
// XLA:CPU runs custom calls in: the online step and the batch pass then give the same bits
// (tested), and the entries that decay at the old end of a ring cost no microcode assists
// (the online path was 40 % slower without it). Values below 2.2e-308 are zero then; the
// recursion's normalisation keeps every quantity that matters far above that. The caller's
// mode is restored on return.
class FlushDenormals {
 public:
#ifdef HSMMGMR_MXCSR
  FlushDenormals() : saved_(_mm_getcsr()) { _mm_setcsr(saved_ | 0x8040u); }
  ~FlushDenormals() { _mm_setcsr(saved_); }

 private:
  unsigned saved_;
#else
  FlushDenormals() {}  // other CPUs: the default mode (XLA's own setting applies in its calls)
#endif
};

// Batch layout shared by both calls: nb outer batches (vmap), M demos, T steps, K states,
// Dm durations.
struct Shape {
  int64_t nb, M, T, K, Dm;
};

ffi::Error GetShape(const ffi::Buffer<ffi::F64>& logb, const ffi::Buffer<ffi::F64>& init,
                    const ffi::Buffer<ffi::F64>& trans, const ffi::Buffer<ffi::F64>& table,
                    Shape* s) {
  auto ld = logb.dimensions();
  auto id = init.dimensions();
  auto td = table.dimensions();
  if (ld.size() < 3 || id.size() < 1 || td.size() < 2)
    return ffi::Error::InvalidArgument("hsmm kernel: logb must be (..., M, T, K)");
  s->K = ld[ld.size() - 1];
  s->T = ld[ld.size() - 2];
  s->M = ld[ld.size() - 3];
  s->Dm = td[td.size() - 2];
  if (id[id.size() - 1] != s->K || td[td.size() - 1] != s->K)
    return ffi::Error::InvalidArgument("hsmm kernel: init/tables do not match K of logb");
  s->nb = s->K > 0 ? static_cast<int64_t>(init.element_count()) / s->K : 0;
  if (s->nb * s->M * s->T * s->K != static_cast<int64_t>(logb.element_count()) ||
      static_cast<int64_t>(trans.element_count()) != s->nb * s->K * s->K ||
      static_cast<int64_t>(table.element_count()) != s->nb * s->Dm * s->K)
    return ffi::Error::InvalidArgument("hsmm kernel: batch dimensions of the operands differ");
  if (s->Dm < 1 || s->T < 1 || s->K < 1)
    return ffi::Error::InvalidArgument("hsmm kernel: empty T, K or d_max");
  return ffi::Error::Success();
}

// (Dm, K) row-major table -> (K, Dm) state-major copy (each state's durations contiguous).
void StateMajor(const double* src, int64_t rows, int64_t K, double* dst) {
  for (int64_t r = 0; r < rows; ++r)
    for (int64_t k = 0; k < K; ++k) dst[k * rows + r] = src[r * K + k];
}

// The dot products below carry their reductions in kLanes independent partial sums: one
// accumulator would make each pass latency-bound on the floating-point add chain (the
// compiler may not reassociate without -ffast-math); the lanes vectorise.
// The entries summed are >= 0 (no signed zeros), so leaving out a lane that holds exactly 0,
// or a term that is exactly 0, changes no bit of a sum: the short paths and the skipped zero
// rows below rely on that.
constexpr int kLanes = 8;

// exp(x) is exactly 0 below this (also with subnormals flushed): its call can be skipped.
constexpr double kExpZero = -750.0;

// Ring buffers (why they are here: docs/performance.md). Each state's duration buffer is a
// ring of Dm entries indexed by segment start (forward) or end (backward), newest first, kept
// twice (positions j and j + Dm) so that the window of live entries is one contiguous span
// whatever the ring offset. A step multiplies every entry of a state by the same factor (the
// state's scaled emission), so that factor is not applied to the entries: it is accumulated in
// a per-state scalar W (true entry = stored entry x W, stored = new value / W at insertion)
// and folded into the ring only when W leaves [kLo, kHi] (then entries that underflow to
// exactly 0 at the old end leave the window). The age-dependent factors (continuation
// probabilities, pmf) are fixed tables per state that the step's dot products read. A step is
// then one read of the live window and of the tables, and one write, instead of a read and a
// write of the whole (K, Dm) buffer.
// W <= 1 keeps every stored entry at least as large as the true one: no value that the shift
// recursion would keep as a normal double underflows in the ring (a component of 1e-290 can
// still grow to dominate a few steps later, by scaled emissions of 1e12 and more per step).
constexpr double kLo = 1e-100, kHi = 1.0;

struct Ring {
  double* buf;  // 2 Dm
  int64_t pos;  // index of the newest entry, in [0, Dm)
  int64_t n;    // live entries (ages 0..n-1); older ones are exactly 0 or dropped
  double W;     // factor not applied to the stored entries yet
};

inline void RingReset(Ring* r, int64_t Dm) {
  std::fill(r->buf, r->buf + 2 * Dm, 0.0);
  r->pos = 0;
  r->n = 0;
  r->W = 1.0;
}

// Push a new entry of true value v (the oldest one drops out when the ring is full).
inline void RingPush(Ring* r, int64_t Dm, int64_t cap, double v) {
  r->pos = r->pos == 0 ? Dm - 1 : r->pos - 1;
  const double x = v / r->W;
  r->buf[r->pos] = x;
  r->buf[r->pos + Dm] = x;
  r->n = std::min(r->n + 1, cap);
}

// Multiply the stored entries of ages [j0, j1) by f (both copies); returns their maximum.
inline double ScaleSpan(double* buf, int64_t pos, int64_t j0, int64_t j1, int64_t Dm, double f) {
  double mx = 0.0;
  for (int64_t j = j0; j < j1; ++j) {
    const int64_t a = pos + j;
    const double x = buf[a] * f;
    buf[a] = x;
    buf[a < Dm ? a + Dm : a - Dm] = x;
    mx = std::max(mx, x);
  }
  return mx;
}

inline bool OutOfRange(double W) { return !(W >= kLo && W <= kHi); }

// Multiply the lazy scale *W of the entries of ages [j0, j1) by f. When the product leaves
// [kLo, kHi] it is folded into the entries instead, the old scale first and f after (the
// product W f itself may overflow: f, a scaled emission, can be ~1e304); returns true then.
// The true entries (stored x W) are bounded, so the partial products stay finite.
inline bool LazyScale(double* buf, int64_t pos, int64_t j0, int64_t j1, int64_t Dm, double* W,
                      double f, double* mx) {
  const double nv = *W * f;
  if (!OutOfRange(nv)) {
    *W = nv;
    return false;
  }
  if (*W != 1.0) ScaleSpan(buf, pos, j0, j1, Dm, *W);
  *W = 1.0;
  if (OutOfRange(f)) {
    *mx = ScaleSpan(buf, pos, j0, j1, Dm, f);
  } else {
    *W = f;
    *mx = 0.0;
    for (int64_t j = j0; j < j1; ++j) *mx = std::max(*mx, buf[pos + j]);
    *mx *= f;
  }
  return true;
}

// Drop exact zeros at the old end of the window.
inline void RingTrim(Ring* r) {
  while (r->n > 0 && r->buf[r->pos + r->n - 1] == 0.0) --r->n;
}

// sum_j x[j] a[j] and sum_j x[j] b[j] over j < n.
inline void Dot2(const double* __restrict x, const double* __restrict a,
                 const double* __restrict b, int64_t n, double* sa_out, double* sb_out) {
  if (n < kLanes) {  // one lane per entry, then the lanes in order: the same sums, the same bits
    double ra = 0.0, rb = 0.0;
    for (int64_t j = 0; j < n; ++j) {
      ra += x[j] * a[j];
      rb += x[j] * b[j];
    }
    *sa_out = ra;
    *sb_out = rb;
    return;
  }
  double sa[kLanes] = {0.0}, sb[kLanes] = {0.0};
  int64_t j = 0;
  for (; j + kLanes <= n; j += kLanes) {
#pragma omp simd
    for (int l = 0; l < kLanes; ++l) {
      sa[l] += x[j + l] * a[j + l];
      sb[l] += x[j + l] * b[j + l];
    }
  }
  for (int l = 0; j < n; ++j, ++l) {
    sa[l] += x[j] * a[j];
    sb[l] += x[j] * b[j];
  }
  double ra = 0.0, rb = 0.0;
  for (int l = 0; l < kLanes; ++l) {
    ra += sa[l];
    rb += sb[l];
  }
  *sa_out = ra;
  *sb_out = rb;
}

// sum_j x[j] a[j], sum_j x[j] b[j], sum_j x[j] c[j] over j < n.
inline void Dot3(const double* __restrict x, const double* __restrict a,
                 const double* __restrict b, const double* __restrict c, int64_t n,
                 double* out) {
  if (n < kLanes) {  // as in Dot2
    double ra = 0.0, rb = 0.0, rc = 0.0;
    for (int64_t j = 0; j < n; ++j) {
      ra += x[j] * a[j];
      rb += x[j] * b[j];
      rc += x[j] * c[j];
    }
    out[0] = ra;
    out[1] = rb;
    out[2] = rc;
    return;
  }
  double sa[kLanes] = {0.0}, sb[kLanes] = {0.0}, sc[kLanes] = {0.0};
  int64_t j = 0;
  for (; j + kLanes <= n; j += kLanes) {
#pragma omp simd
    for (int l = 0; l < kLanes; ++l) {
      sa[l] += x[j + l] * a[j + l];
      sb[l] += x[j + l] * b[j + l];
      sc[l] += x[j + l] * c[j + l];
    }
  }
  for (int l = 0; j < n; ++j, ++l) {
    sa[l] += x[j] * a[j];
    sb[l] += x[j] * b[j];
    sc[l] += x[j] * c[j];
  }
  double ra = 0.0, rb = 0.0, rc = 0.0;
  for (int l = 0; l < kLanes; ++l) {
    ra += sa[l];
    rb += sb[l];
    rc += sc[l];
  }
  out[0] = ra;
  out[1] = rb;
  out[2] = rc;
}

// Number of leading entries of a table row that can be non-zero (the window cap).
inline int64_t Support(const double* a, const double* b, int64_t n) {
  int64_t s = n;
  while (s > 1 && a[s - 1] == 0.0 && b[s - 1] == 0.0) --s;
  return s;
}

// ------------------------------------------------------------------------------------------
// Forward: F_t(d, i) shift recursion of _hsmm_ops.py, normalised every step.
// ------------------------------------------------------------------------------------------
// With X_t(d) = F_t(d) before the emission of step t: X_t(1) = s_{t-1},
// X_t(d) = s_{t-d} Cp(d) prod_{r=t-d+1}^{t-1} w_r, Cp(d) = prod_{k<d} cont(k). The ring holds
// s_u by segment start u (newest first: age index j = d - 1), the scaled emissions w_r go into
// the lazy scale, and pred = sum_d X_t(d), hsum = sum_d hazard(d) X_t(d) are two dot products
// with fixed tables of Cp and hazard Cp. Cp itself can fall below the range of a double (a
// state forced by the data far beyond its likely durations: the shift recursion keeps such
// entries O(1) because each step's tiny continuation meets a large scaled emission), so the
// ages of a state are split into chunks within which Cp falls by at most kLo: chunk c holds
// its entries as X / (V_c Crel(j)), Crel(j) = Cp(j) / Cp(first age of c), with its own lazy
// scale V_c, and the one entry that ages across a chunk boundary per step is converted by the
// boundary ratio rz_c = Cp(first age of c + 1) / Cp(first age of c). Ages stop (the window's
// cap) only where a continuation probability is exactly 0.
struct FwdTables {
  std::vector<double> crel, hcrel;      // (K, Dm)
  std::vector<double> rza, rzb;         // boundary ratio rz_c = rza_c rzb_c (K, Dm)
  std::vector<int64_t> cb;              // chunk starts (K, Dm + 1), cb[nch] = cap
  std::vector<int64_t> nch, cap;        // (K)
};

void MakeFwdTables(const double* haz, const double* cnt, int64_t K, int64_t Dm, FwdTables* f) {
  f->crel.assign(K * Dm, 0.0);
  f->hcrel.assign(K * Dm, 0.0);
  f->rza.assign(K * Dm, 0.0);
  f->rzb.assign(K * Dm, 0.0);
  f->cb.assign(K * (Dm + 1), 0);
  f->nch.assign(K, 0);
  f->cap.assign(K, Dm);
  for (int64_t i = 0; i < K; ++i) {
    double* cr = &f->crel[i * Dm];
    int64_t* cb = &f->cb[i * (Dm + 1)];
    int64_t nc = 0;
    cb[nc++] = 0;
    double prod = 1.0;
    int64_t cap = Dm;
    for (int64_t j = 0; j < Dm; ++j) {
      if (j > 0) {
        const double cj = cnt[i * (Dm - 1) + j - 1];
        if (cj == 0.0) {  // the survival is exactly 0 from here on
          cap = j;
          break;
        }
        const double next = prod * cj;
        if (next < kLo) {
          // new chunk: Crel restarts at 1; the boundary ratio prod * cj is kept as its two
          // factors (their product may be below the range of a double)
          f->rza[i * Dm + nc - 1] = prod;
          f->rzb[i * Dm + nc - 1] = cj;
          cb[nc++] = j;
          prod = 1.0;
        } else {
          prod = next;
        }
      }
      cr[j] = prod;
      f->hcrel[i * Dm + j] = haz[i * Dm + j] * prod;
    }
    f->nch[i] = nc;
    f->cap[i] = cap;
    cb[nc] = cap;
  }
}

// Everything a forward pass carries from one step to the next (O(K Dm)): the rings, the chunk
// scales V (K, Dm) and the start weights s (K); `work` is scratch. The memory is the caller's.
struct FwdState {
  double* rbuf;  // 2 K Dm
  Ring* rings;   // K
  double* V;     // K Dm
  double* work;  // 4 K: s, pred, hsum, bt
};

void ForwardReset(const double* init, int64_t K, int64_t Dm, FwdState* st) {
  double* s = st->work;
  for (int64_t i = 0; i < K; ++i) {
    st->rings[i].buf = st->rbuf + i * 2 * Dm;
    RingReset(&st->rings[i], Dm);
    s[i] = init[i];
    for (int64_t c = 0; c < Dm; ++c) st->V[i * Dm + c] = 1.0;
  }
}

// One step of the forward recursion: the (K) log-emissions lb of step t in; the scaled
// segment-end forward variable a (K) and the filtered occupancy o (K) out; returns
// log p(z_t | z_{1:t-1}) (-inf when no state can explain z_t: then a = o = 0). The batch pass
// (ForwardOne) and the online filter (OnlineStep) both run this function.
double ForwardStep(const double* lb, const double* trans, const FwdTables& tb, int64_t K,
                   int64_t Dm, FwdState* st, double* a, double* o) {
  Ring* rings = st->rings;
  double* V = st->V;
  double* s = st->work;      // start weights s_{t-1} (K)
  double* pred = s + K;      // predicted occupancy (K)
  double* hsum = pred + K;   // hazard-weighted buffer (K)
  double* bt = hsum + K;     // scaled emissions (K)
  for (int64_t i = 0; i < K; ++i) {
    Ring* r = &rings[i];
    double* Vi = V + i * Dm;
    const int64_t* cb = &tb.cb[i * (Dm + 1)];
    const int64_t nc = tb.nch[i];
    r->W = Vi[0];
    RingPush(r, Dm, tb.cap[i], s[i]);
    double ap = 0.0, ah = 0.0;
    for (int64_t c = 0; c < nc && cb[c] < r->n; ++c) {
      const int64_t j0 = cb[c], j1 = std::min(cb[c + 1], r->n);
      if (c > 0) {  // the entry that just aged into chunk c: from chunk c - 1's form
        const int64_t ix = r->pos + j0;
        // in an order whose partial products stay between the stored and the converted
        // value (no premature underflow or overflow)
        const double ratio = Vi[c - 1] / Vi[c];
        const double z1 = tb.rzb[i * Dm + c - 1], z2 = tb.rza[i * Dm + c - 1];
        const double x = ratio >= 1.0 ? r->buf[ix] * ratio * z2 * z1
                                      : r->buf[ix] * z1 * z2 * ratio;
        r->buf[ix] = x;
        r->buf[ix < Dm ? ix + Dm : ix - Dm] = x;
      }
      double sp, sh;
      Dot2(r->buf + r->pos + j0, &tb.crel[i * Dm + j0], &tb.hcrel[i * Dm + j0], j1 - j0, &sp,
           &sh);
      ap += Vi[c] * sp;
      ah += Vi[c] * sh;
    }
    pred[i] = ap;
    hsum[i] = ah;
  }
  // emission offset m_t = max_i (log b + log pred): c_t >= 1 (see _hsmm_ops.py)
  // The logs (K per step, a visible share of the step) are taken only where they can matter:
  // pred <= 1 gives log(pred) <= 0 and lb + log(pred) <= lb, so a state whose lb is not above
  // the running maximum cannot raise it; m is the maximum of the same values as with every log
  // taken (the same bits; a NaN term never wins, as in std::max from -inf).
  int64_t imax = 0;
  double lbmax = -kInf;
  for (int64_t i = 0; i < K; ++i)
    if (lb[i] > lbmax) {
      lbmax = lb[i];
      imax = i;
    }
  double m = lb[imax] + std::log(pred[imax]);
  if (std::isnan(m)) m = -kInf;
  for (int64_t i = 0; i < K; ++i) {
    if (pred[i] <= 1.0 && lb[i] <= m) continue;
    m = std::max(m, lb[i] + std::log(pred[i]));
  }
  if (!std::isfinite(m)) m = lbmax;
  double c = 0.0;
  for (int64_t i = 0; i < K; ++i) {
    const double x = lb[i] - m;
    bt[i] = x < kExpZero ? 0.0 : std::exp(std::min(x, kClip));
    c += pred[i] * bt[i];
  }
  for (int64_t i = 0; i < K; ++i) {
    const double w = c > 0.0 ? bt[i] / c : 0.0;
    a[i] = w * hsum[i];
    o[i] = pred[i] * w;
    Ring* r = &rings[i];
    double* Vi = V + i * Dm;
    const int64_t* cb = &tb.cb[i * (Dm + 1)];
    for (int64_t k = 0; k < tb.nch[i]; ++k) {
      if (cb[k] >= r->n) {  // empty chunk: its scale is free
        Vi[k] = 1.0;
        continue;
      }
      double unused;
      LazyScale(r->buf, r->pos, cb[k], std::min(cb[k + 1], r->n), Dm, &Vi[k], w, &unused);
    }
    RingTrim(r);
  }
  const double ell = std::log(c) + m;
  // s_t(i) = sum_j alpha_t(j) A[j, i]
  for (int64_t i = 0; i < K; ++i) s[i] = 0.0;
  for (int64_t j = 0; j < K; ++j) {
    const double aj = a[j];
    if (aj == 0.0) continue;  // adds exact zeros (A is finite)
    const double* Aj = trans + j * K;
    for (int64_t i = 0; i < K; ++i) s[i] += aj * Aj[i];
  }
  return ell;
}

void ForwardOne(const double* lb_all, const double* init, const double* trans,
                const FwdTables& tb, int64_t T, int64_t K, int64_t Dm, double* alpha_out,
                double* ell_out, double* occ_out, FwdState* st) {
  ForwardReset(init, K, Dm, st);
  for (int64_t t = 0; t < T; ++t)
    ell_out[t] = ForwardStep(lb_all + t * K, trans, tb, K, Dm, st, alpha_out + t * K,
                             occ_out + t * K);
}

ffi::Error ForwardImpl(ffi::Buffer<ffi::F64> logb, ffi::Buffer<ffi::F64> init,
                       ffi::Buffer<ffi::F64> trans, ffi::Buffer<ffi::F64> hazard,
                       ffi::Buffer<ffi::F64> cont, ffi::ResultBuffer<ffi::F64> alpha,
                       ffi::ResultBuffer<ffi::F64> ell, ffi::ResultBuffer<ffi::F64> occ) {
  FlushDenormals ftz;
  Shape sh;
  ffi::Error err = GetShape(logb, init, trans, hazard, &sh);
  if (err.failure()) return err;
  const int64_t K = sh.K, Dm = sh.Dm, T = sh.T, M = sh.M;
  if (static_cast<int64_t>(cont.element_count()) != sh.nb * (Dm - 1) * K)
    return ffi::Error::InvalidArgument("hsmm forward: cont must be (..., d_max - 1, K)");
  std::vector<double> haz(K * Dm), cbuf(K * Dm);
  FwdTables tb;
  const int nt = KernelThreads(M);
  for (int64_t b = 0; b < sh.nb; ++b) {
    StateMajor(hazard.typed_data() + b * Dm * K, Dm, K, haz.data());
    if (Dm > 1) StateMajor(cont.typed_data() + b * (Dm - 1) * K, Dm - 1, K, cbuf.data());
    MakeFwdTables(haz.data(), cbuf.data(), K, Dm, &tb);
    const double* in = init.typed_data() + b * K;
    const double* A = trans.typed_data() + b * K * K;
    auto run = [&](int64_t m0, int64_t m1) {
      FlushDenormals ftz_here;  // a new thread starts without the flush
      std::vector<double> rbuf(2 * K * Dm), V(K * Dm), work(4 * K);
      std::vector<Ring> rings(K);
      FwdState st{rbuf.data(), rings.data(), V.data(), work.data()};
      for (int64_t m = m0; m < m1; ++m) {
        const int64_t dm = b * M + m;
        ForwardOne(logb.typed_data() + dm * T * K, in, A, tb, T, K, Dm,
                   alpha->typed_data() + dm * T * K, ell->typed_data() + dm * T,
                   occ->typed_data() + dm * T * K, &st);
      }
    };
    OverBlocks(M, nt, run);
  }
  return ffi::Error::Success();
}

// ------------------------------------------------------------------------------------------
// Backward + expected statistics: H_t(e, i) recursion of _hsmm_ops.py.
// ------------------------------------------------------------------------------------------
// The ring of state i holds H_{t+1}(e) by segment end (newest = e = 0, beta_{t+1}); the step's
// emission factor b_t (scaled) goes into W, after which the true entries are Q_t(e) =
// b_t H_{t+1}(e) and beta*_t = sum_e p(e + 1) Q_t(e). The duration moments sum_d d^k N(d) are
// accumulated directly, as s_hat_t w_t sum_e p(e + 1) (e + 1)^k Q_t(e) (the same dot product
// with two more fixed tables), so no (K, Dm) count table is written per step. The buffer is
// renormalised every step by an upper bound of its maximum (each state's bound is multiplied by
// the same factor as its entries and raised by the new entry; exact again at every fold),
// folded into the next step's emission factor as in the JAX kernel.
// p, pd, pd2: (K, Dm) state-major p(e + 1) (e + 1)^k, k = 0, 1, 2.
void BackwardOne(const double* lb_all, int64_t L, const double* alpha, const double* ell,
                 const double* init, const double* A, const double* p, const double* pd,
                 const double* pd2, const int64_t* cap, int64_t T, int64_t K, int64_t Dm,
                 double* logL_out, double* gamma, double* u0, double* xi, double* dur,
                 double* rbuf, Ring* rings, double* umax, double* endat, double* work) {
  double* bstar = work;       // (K)
  double* beta = bstar + K;   // (K)
  double* vnext = beta + K;   // v_{t+1} (K)
  double* shat = vnext + K;   // s_hat_t (K)
  double* unext = shat + K;   // u_{t+1} (K)
  std::vector<int64_t> nz(K), nza(K);
  std::fill(gamma, gamma + T * K, 0.0);
  std::fill(xi, xi + K * K, 0.0);
  std::fill(u0, u0 + K, 0.0);
  std::fill(dur, dur + 3 * K, 0.0);
  if (L < 1) {
    *logL_out = -kInf;  // not reached: the Python side requires lengths >= 1
    return;
  }
  L = std::min(L, T);
  // logL = sum_{t<L} ell_t + log sum_i alpha_L(i)
  double lamT = 0.0;
  for (int64_t t = 0; t < L; ++t) lamT += ell[t];
  double sa = 0.0;
  for (int64_t i = 0; i < K; ++i) sa += alpha[(L - 1) * K + i];
  const double lsa = std::log(sa);
  const double logL = lamT + lsa;
  *logL_out = logL;
  const bool finite = std::isfinite(logL);
  // The posterior weight of step t is w_t = exp(lam_t + om_t - logL) (lam_t = sum_{s<t} ell_s
  // forward, om_t the backward log-scale). lam_t, om_t and logL are each of the size of logL
  // (1e4 on the standard workload), so forming them apart loses eps |logL| ~ 1e-12. Since
  // logL - lam_t = sum_{s>=t} ell_s + log sum alpha_L, the exponent is accumulated instead as
  // dacc_t = om_t - sum_{s>=t} ell_s, whose increments and size stay O(1).
  const double endw = std::exp(std::min(-lsa, kClip));

  for (int64_t i = 0; i < K; ++i) {
    rings[i].buf = rbuf + i * 2 * Dm;
    RingReset(&rings[i], Dm);
    RingPush(&rings[i], Dm, cap[i], 1.0);  // H_L = [1, 0, ...]
    umax[i] = 1.0;
  }
  double dacc = 0.0;  // om_t - sum_{s>=t} ell_s (om: log-scale of the stored buffer)
  double lmx = 0.0;   // log of the norm of the stored buffer not applied yet
  double rmx = 1.0;   // its inverse
  double mom[3];
  for (int64_t t = L - 1; t >= 0; --t) {
    const double* lb = lb_all + t * K;
    if ((L - 1 - t) % Dm == Dm - 1) {
      // the bound of a state stays loose once its largest entry has left the window: made
      // exact again every Dm steps (K Dm work per Dm steps)
      for (int64_t i = 0; i < K; ++i) {
        const Ring* r = &rings[i];
        double mxr = 0.0;
        for (int64_t j = 0; j < r->n; ++j) mxr = std::max(mxr, r->buf[r->pos + j]);
        umax[i] = mxr * r->W;
      }
    }
    double mB = -kInf;
    for (int64_t i = 0; i < K; ++i) mB = std::max(mB, lb[i]);
    dacc += (mB + lmx) - ell[t];
    const double lw = finite ? dacc - lsa : -kInf;
    const double w = std::exp(std::min(lw, kClip));
    // s_hat_t: start weights at boundary t (pi at t = 0)
    if (t == 0) {
      for (int64_t i = 0; i < K; ++i) shat[i] = init[i];
    } else {
      for (int64_t i = 0; i < K; ++i) shat[i] = 0.0;
      const double* ap = alpha + (t - 1) * K;
      for (int64_t j = 0; j < K; ++j) {
        if (ap[j] == 0.0) continue;  // adds exact zeros
        const double* Aj = A + j * K;
        for (int64_t i = 0; i < K; ++i) shat[i] += ap[j] * Aj[i];
      }
    }
    for (int64_t i = 0; i < K; ++i) {
      // Q(e) = b_t H_{t+1}(e) (segment of duration e+1 starting at row t), beta*_t = sum p Q,
      // duration moments += s_hat_t w_t sum p(e+1) (e+1)^k Q(e)
      const double xb = lb[i] - mB;
      const double bti = (xb < kExpZero ? 0.0 : std::exp(xb)) * rmx;
      Ring* r = &rings[i];
      umax[i] *= bti;
      double mxr;
      if (LazyScale(r->buf, r->pos, 0, r->n, Dm, &r->W, bti, &mxr)) {
        umax[i] = mxr;  // exact again
        RingTrim(r);
      }
      Dot3(r->buf + r->pos, p + i * Dm, pd + i * Dm, pd2 + i * Dm, r->n, mom);
      const double coef = shat[i] * w;
      bstar[i] = r->W * mom[0];
      dur[i] += coef * bstar[i];
      dur[K + i] += coef * (r->W * mom[1]);
      dur[2 * K + i] += coef * (r->W * mom[2]);
    }
    double mx = 0.0;
    int64_t nb = 0;  // the states with beta*_t(i) != 0: the others add exact zeros
    for (int64_t i = 0; i < K; ++i)
      if (bstar[i] != 0.0) nz[nb++] = i;
    for (int64_t j = 0; j < K; ++j) {
      double b = 0.0;
      const double* Aj = A + j * K;
      for (int64_t k = 0; k < nb; ++k) b += Aj[nz[k]] * bstar[nz[k]];
      beta[j] = b;
      // H_t(0) = beta_t, H_t(e + 1) = Q_t(e): the push ages the ring
      Ring* r = &rings[j];
      RingPush(r, Dm, cap[j], b);
      umax[j] = std::max(umax[j], b);
      mx = std::max(mx, umax[j]);
    }
    // segment starts s_hat u and ends alpha v_{t+1} (gamma by their cumulative sums below);
    // xi_raw[j, i] += alpha_{t}(j) u_{t+1}(i)
    const double* at = alpha + t * K;
    int64_t na = 0;  // the states with alpha_t(j) != 0
    for (int64_t j = 0; j < K; ++j)
      if (at[j] != 0.0) nza[na++] = j;
    for (int64_t i = 0; i < K; ++i) {
      const double u = bstar[i] * w;
      gamma[t * K + i] = shat[i] * u;
      const double vn = (t == L - 1) ? endw : vnext[i];
      endat[t * K + i] = at[i] * vn;
      if (t < L - 1 && unext[i] != 0.0) {  // zeros add exact zeros
        for (int64_t k = 0; k < na; ++k) xi[nza[k] * K + i] += at[nza[k]] * unext[i];
      }
      unext[i] = u;
      vnext[i] = beta[i] * w;
    }
    lmx = mx > 0.0 ? std::log(mx) : 0.0;
    rmx = mx > 0.0 ? 1.0 / mx : 1.0;
  }
  for (int64_t i = 0; i < K; ++i) u0[i] = unext[i];
  // gamma_t = cumsum(starts)_t - cumsum(ends)_t + ends_t, clipped to [0, 1]
  std::vector<double> cs(K, 0.0), ce(K, 0.0);
  for (int64_t t = 0; t < L; ++t)
    for (int64_t i = 0; i < K; ++i) {
      cs[i] += gamma[t * K + i];
      ce[i] += endat[t * K + i];
      const double g = cs[i] - ce[i] + endat[t * K + i];
      gamma[t * K + i] = std::min(std::max(g, 0.0), 1.0);
    }
}

ffi::Error BackwardImpl(ffi::Buffer<ffi::F64> logb, ffi::Buffer<ffi::S32> lengths,
                        ffi::Buffer<ffi::F64> alpha, ffi::Buffer<ffi::F64> ell,
                        ffi::Buffer<ffi::F64> init, ffi::Buffer<ffi::F64> trans,
                        ffi::Buffer<ffi::F64> pmf, ffi::ResultBuffer<ffi::F64> logL,
                        ffi::ResultBuffer<ffi::F64> gamma, ffi::ResultBuffer<ffi::F64> u0,
                        ffi::ResultBuffer<ffi::F64> xi, ffi::ResultBuffer<ffi::F64> dur) {
  FlushDenormals ftz;
  Shape sh;
  ffi::Error err = GetShape(logb, init, trans, pmf, &sh);
  if (err.failure()) return err;
  const int64_t K = sh.K, Dm = sh.Dm, T = sh.T, M = sh.M;
  if (static_cast<int64_t>(lengths.element_count()) != sh.nb * M ||
      alpha.element_count() != logb.element_count() ||
      static_cast<int64_t>(ell.element_count()) != sh.nb * M * T)
    return ffi::Error::InvalidArgument("hsmm backward: lengths/alpha/ell do not match logb");
  std::vector<double> p(K * Dm), pd(K * Dm), pd2(K * Dm);
  std::vector<int64_t> cap(K);
  const int nt = KernelThreads(M);
  for (int64_t b = 0; b < sh.nb; ++b) {
    StateMajor(pmf.typed_data() + b * Dm * K, Dm, K, p.data());
    for (int64_t i = 0; i < K; ++i) {
      for (int64_t e = 0; e < Dm; ++e) {
        const double d = static_cast<double>(e + 1);
        pd[i * Dm + e] = d * p[i * Dm + e];
        pd2[i * Dm + e] = d * d * p[i * Dm + e];
      }
      cap[i] = Support(p.data() + i * Dm, p.data() + i * Dm, Dm);
    }
    const double* in = init.typed_data() + b * K;
    const double* A = trans.typed_data() + b * K * K;
    auto run = [&](int64_t m0, int64_t m1) {
      FlushDenormals ftz_here;
      std::vector<double> rbuf(2 * K * Dm), umax(K), endat(T * K), work(5 * K);
      std::vector<Ring> rings(K);
      for (int64_t m = m0; m < m1; ++m) {
        const int64_t dm = b * M + m;
        BackwardOne(logb.typed_data() + dm * T * K, lengths.typed_data()[dm],
                    alpha.typed_data() + dm * T * K, ell.typed_data() + dm * T, in, A, p.data(),
                    pd.data(), pd2.data(), cap.data(), T, K, Dm, logL->typed_data() + dm,
                    gamma->typed_data() + dm * T * K, u0->typed_data() + dm * K,
                    xi->typed_data() + dm * K * K, dur->typed_data() + dm * 3 * K, rbuf.data(),
                    rings.data(), umax.data(), endat.data(), work.data());
      }
    };
    OverBlocks(M, nt, run);
  }
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(HsmmForward, ForwardImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Ret<ffi::Buffer<ffi::F64>>()
                                  .Ret<ffi::Buffer<ffi::F64>>()
                                  .Ret<ffi::Buffer<ffi::F64>>());

XLA_FFI_DEFINE_HANDLER_SYMBOL(HsmmBackward, BackwardImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::S32>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Arg<ffi::Buffer<ffi::F64>>()
                                  .Ret<ffi::Buffer<ffi::F64>>()
                                  .Ret<ffi::Buffer<ffi::F64>>()
                                  .Ret<ffi::Buffer<ffi::F64>>()
                                  .Ret<ffi::Buffer<ffi::F64>>()
                                  .Ret<ffi::Buffer<ffi::F64>>());

// ------------------------------------------------------------------------------------------
// Python module: the handlers as PyCapsules for jax.ffi.register_ffi_target, and the XLA FFI
// header version this was compiled against (checked by _ffi.py against the running jaxlib).
// ------------------------------------------------------------------------------------------
#ifndef HSMMGMR_JAXLIB_VERSION
#define HSMMGMR_JAXLIB_VERSION "unknown"
#endif

// The online filter (hsmmgmr.models.online.HSMMFilter): one ForwardStep per control tick on a
// state kept between calls, owned by a PyCapsule. Plain CPython calls (METH_FASTCALL, buffer
// protocol), not XLA: a JAX dispatch per tick would cost more than the whole step.
namespace {

constexpr const char* kOnlineName = "hsmmgmr.models._hsmm_kernel.OnlineForward";

struct Online {
  int64_t K = 0, Dm = 0;
  std::vector<double> init, trans, rbuf, V, work, a, o;
  std::vector<Ring> rings;
  FwdTables tb;
  FwdState st{};
};

void OnlineFree(PyObject* cap) {
  delete static_cast<Online*>(PyCapsule_GetPointer(cap, kOnlineName));
}

using hsmmgmr::GetF64;

Online* GetOnline(PyObject* cap) {
  return static_cast<Online*>(PyCapsule_GetPointer(cap, kOnlineName));
}

}  // namespace

// online_new(K, d_max, init (K), trans (K, K), hazard (d_max, K), cont (d_max - 1, K))
static PyObject* OnlineNew(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  FlushDenormals ftz;  // the tables too, as in the batch call
  if (nargs != 6) {
    PyErr_SetString(PyExc_TypeError, "online_new(K, d_max, init, trans, hazard, cont)");
    return nullptr;
  }
  const long long K = PyLong_AsLongLong(args[0]), Dm = PyLong_AsLongLong(args[1]);
  if (PyErr_Occurred()) return nullptr;
  if (K < 1 || Dm < 1) {
    PyErr_SetString(PyExc_ValueError, "online_new: K and d_max must be >= 1");
    return nullptr;
  }
  Py_buffer vi, vt, vh, vc;
  if (!GetF64(args[2], K, false, "init", &vi)) return nullptr;
  if (!GetF64(args[3], K * K, false, "trans", &vt)) {
    PyBuffer_Release(&vi);
    return nullptr;
  }
  if (!GetF64(args[4], Dm * K, false, "hazard", &vh)) {
    PyBuffer_Release(&vi);
    PyBuffer_Release(&vt);
    return nullptr;
  }
  if (!GetF64(args[5], (Dm - 1) * K, false, "cont", &vc)) {
    PyBuffer_Release(&vi);
    PyBuffer_Release(&vt);
    PyBuffer_Release(&vh);
    return nullptr;
  }
  Online* on = new Online();
  on->K = K;
  on->Dm = Dm;
  const double* pi = static_cast<const double*>(vi.buf);
  const double* pt = static_cast<const double*>(vt.buf);
  on->init.assign(pi, pi + K);
  on->trans.assign(pt, pt + K * K);
  std::vector<double> haz(K * Dm), cbuf(K * Dm, 0.0);
  StateMajor(static_cast<const double*>(vh.buf), Dm, K, haz.data());
  if (Dm > 1) StateMajor(static_cast<const double*>(vc.buf), Dm - 1, K, cbuf.data());
  PyBuffer_Release(&vi);
  PyBuffer_Release(&vt);
  PyBuffer_Release(&vh);
  PyBuffer_Release(&vc);
  MakeFwdTables(haz.data(), cbuf.data(), K, Dm, &on->tb);
  on->rbuf.assign(2 * K * Dm, 0.0);
  on->V.assign(K * Dm, 1.0);
  on->work.assign(4 * K, 0.0);
  on->a.assign(K, 0.0);
  on->o.assign(K, 0.0);
  on->rings.resize(K);
  on->st = FwdState{on->rbuf.data(), on->rings.data(), on->V.data(), on->work.data()};
  ForwardReset(on->init.data(), K, Dm, &on->st);
  PyObject* cap = PyCapsule_New(on, kOnlineName, OnlineFree);
  if (cap == nullptr) delete on;
  return cap;
}

static PyObject* OnlineReset(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  Online* on = nargs == 1 ? GetOnline(args[0]) : nullptr;
  if (on == nullptr) {
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "online_reset(state)");
    return nullptr;
  }
  ForwardReset(on->init.data(), on->K, on->Dm, &on->st);
  Py_RETURN_NONE;
}

// The state between ticks as one float64 vector (rings, their offsets, counts and lazy scales,
// the chunk scales, the start weights), for pickling: online_save(state) -> bytes,
// online_load(state, bytes).
namespace {
int64_t OnlineSize(const Online* on) { return 3 * on->K * on->Dm + 4 * on->K; }
}  // namespace

static PyObject* OnlineSave(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  Online* on = nargs == 1 ? GetOnline(args[0]) : nullptr;
  if (on == nullptr) {
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "online_save(state)");
    return nullptr;
  }
  const int64_t K = on->K;
  std::vector<double> v(OnlineSize(on));
  double* p = v.data();
  p = std::copy(on->rbuf.begin(), on->rbuf.end(), p);
  p = std::copy(on->V.begin(), on->V.end(), p);
  p = std::copy(on->work.begin(), on->work.begin() + K, p);
  for (int64_t i = 0; i < K; ++i) {
    *p++ = static_cast<double>(on->rings[i].pos);
    *p++ = static_cast<double>(on->rings[i].n);
    *p++ = on->rings[i].W;
  }
  return PyBytes_FromStringAndSize(reinterpret_cast<const char*>(v.data()),
                                   static_cast<Py_ssize_t>(v.size() * sizeof(double)));
}

static PyObject* OnlineLoad(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  Online* on = nargs == 2 ? GetOnline(args[0]) : nullptr;
  if (on == nullptr) {
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "online_load(state, data)");
    return nullptr;
  }
  Py_buffer vb;
  if (PyObject_GetBuffer(args[1], &vb, PyBUF_C_CONTIGUOUS) < 0) return nullptr;
  const int64_t K = on->K, n = OnlineSize(on);
  if (vb.len != static_cast<Py_ssize_t>(n * sizeof(double))) {
    PyBuffer_Release(&vb);
    PyErr_SetString(PyExc_ValueError, "online_load: the saved state is for another model");
    return nullptr;
  }
  const double* p = static_cast<const double*>(vb.buf);
  std::copy(p, p + on->rbuf.size(), on->rbuf.begin());
  p += on->rbuf.size();
  std::copy(p, p + on->V.size(), on->V.begin());
  p += on->V.size();
  std::copy(p, p + K, on->work.begin());
  p += K;
  for (int64_t i = 0; i < K; ++i) {
    on->rings[i].buf = on->rbuf.data() + i * 2 * on->Dm;
    on->rings[i].pos = static_cast<int64_t>(*p++);
    on->rings[i].n = static_cast<int64_t>(*p++);
    on->rings[i].W = *p++;
  }
  PyBuffer_Release(&vb);
  Py_RETURN_NONE;
}

// online_step(state, lb (K), h (K, written)) -> log p(z_t | z_{1:t-1}); h is the filtered
// occupancy normalised to sum 1, or all 0 (and the result -inf) when no state explains z_t.
static PyObject* OnlineStep(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  FlushDenormals ftz;
  Online* on = nargs == 3 ? GetOnline(args[0]) : nullptr;
  if (on == nullptr) {
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "online_step(state, lb, h)");
    return nullptr;
  }
  Py_buffer vl, vh;
  if (!GetF64(args[1], on->K, false, "lb", &vl)) return nullptr;
  if (!GetF64(args[2], on->K, true, "h", &vh)) {
    PyBuffer_Release(&vl);
    return nullptr;
  }
  const double ell = ForwardStep(static_cast<const double*>(vl.buf), on->trans.data(), on->tb,
                                 on->K, on->Dm, &on->st, on->a.data(), on->o.data());
  double* h = static_cast<double*>(vh.buf);
  double so = 0.0;
  for (int64_t i = 0; i < on->K; ++i) so += on->o[i];
  for (int64_t i = 0; i < on->K; ++i) h[i] = so > 0.0 ? on->o[i] / so : 0.0;
  PyBuffer_Release(&vl);
  PyBuffer_Release(&vh);
  return PyFloat_FromDouble(so > 0.0 ? ell : -kInf);
}

// online_predict(state, out (n K, written)): the predicted occupancy h_{t+tau|t}(i) =
// P(s_{t+tau} = i | z_1..z_t), tau = 1..n (docs/method.md section 4): ForwardStep continued
// with every log-emission 0 (no observation ahead) on a copy of the state, which is left as it
// was. A row is all 0 where no state can go on (every segment has run out of d_max).
// online_predict(state, out, trans): the same with the transition matrix trans (K K) in place
// of the model's for the steps ahead (the tracker stops the prediction at the state the
// demonstrations end in: its row is 0).
static PyObject* OnlinePredict(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  FlushDenormals ftz;
  Online* on = (nargs == 2 || nargs == 3) ? GetOnline(args[0]) : nullptr;
  if (on == nullptr) {
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "online_predict(state, out[, trans])");
    return nullptr;
  }
  const int64_t K = on->K, Dm = on->Dm;
  const Py_ssize_t n = PyObject_Length(args[1]);
  if (n < 0) return nullptr;
  Py_buffer vh, vt;
  if (!GetF64(args[1], n * K, true, "out", &vh)) return nullptr;
  const double* trans = on->trans.data();
  const bool own = nargs == 3 && args[2] != Py_None;
  if (own) {
    if (!GetF64(args[2], K * K, false, "trans", &vt)) {
      PyBuffer_Release(&vh);
      return nullptr;
    }
    trans = static_cast<const double*>(vt.buf);
  }
  std::vector<double> rbuf(on->rbuf), V(on->V), work(on->work), a(K), o(K), lb(K, 0.0);
  std::vector<Ring> rings(on->rings);
  for (int64_t i = 0; i < K; ++i) rings[i].buf = rbuf.data() + i * 2 * Dm;
  FwdState st{rbuf.data(), rings.data(), V.data(), work.data()};
  double* h = static_cast<double*>(vh.buf);
  for (Py_ssize_t t = 0; t < n; ++t) {
    ForwardStep(lb.data(), trans, on->tb, K, Dm, &st, a.data(), o.data());
    double so = 0.0;
    for (int64_t i = 0; i < K; ++i) so += o[i];
    for (int64_t i = 0; i < K; ++i) h[t * K + i] = so > 0.0 ? o[i] / so : 0.0;
  }
  PyBuffer_Release(&vh);
  if (own) PyBuffer_Release(&vt);
  Py_RETURN_NONE;
}

// lqt_first(A (n n), B (n m), mu (H n), Q (H n n), R (m m), xi0 (n), u (m, written)): the
// first control of finite-horizon linear quadratic tracking by the backward Riccati recursion
// of hsmmgmr.models.lqt.lqt_riccati (its docstring has the equations; that numpy function is
// the reference this is tested against). Plain loops: n and m are a few to a few tens, H tens,
// so the recursion's O(H n^3) is microseconds, where numpy spends ~50 us a step in call
// overhead. ValueError when S = R + B^T P B is not positive definite.
static PyObject* LqtFirst(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 7) {
    PyErr_SetString(PyExc_TypeError, "lqt_first(A, B, mu, Q, R, xi0, u)");
    return nullptr;
  }
  const Py_ssize_t n = PyObject_Length(args[5]), m = PyObject_Length(args[6]);
  const Py_ssize_t H = PyObject_Length(args[2]);
  if (n < 1 || m < 1 || H < 1) {
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "lqt_first: empty argument");
    return nullptr;
  }
  Py_buffer v[7];
  const Py_ssize_t sizes[7] = {n * n, n * m, H * n, H * n * n, m * m, n, m};
  const char* names[7] = {"A", "B", "mu", "Q", "R", "xi0", "u"};
  int got = 0;
  for (; got < 7; ++got)
    if (!GetF64(args[got], sizes[got], got == 6, names[got], &v[got])) break;
  if (got < 7) {
    for (int k = 0; k < got; ++k) PyBuffer_Release(&v[k]);
    return nullptr;
  }
  const double* A = static_cast<const double*>(v[0].buf);
  const double* B = static_cast<const double*>(v[1].buf);
  const double* mu = static_cast<const double*>(v[2].buf);
  const double* Q = static_cast<const double*>(v[3].buf);
  const double* R = static_cast<const double*>(v[4].buf);
  const double* xi0 = static_cast<const double*>(v[5].buf);
  double* u = static_cast<double*>(v[6].buf);
  std::vector<double> P(n * n), p(n), PB(n * m), S(m * m), W(m * n), Kt(m * n), kt(m), Bp(m),
      Acl(n * n), T1(n * n), Pn(n * n), pn(n);
  const double* QH = Q + (H - 1) * n * n;
  const double* mH = mu + (H - 1) * n;
  for (Py_ssize_t i = 0; i < n * n; ++i) P[i] = QH[i];
  for (Py_ssize_t i = 0; i < n; ++i) {
    double a = 0.0;
    for (Py_ssize_t j = 0; j < n; ++j) a += QH[i * n + j] * mH[j];
    p[i] = a;
  }
  bool ok = true;
  for (Py_ssize_t tau = H - 1; tau >= 0 && ok; --tau) {
    // PB = P B (n m); S = R + B^T PB (m m); W = PB^T A (m n); Bp = B^T p (m)
    for (Py_ssize_t i = 0; i < n; ++i)
      for (Py_ssize_t c = 0; c < m; ++c) {
        double a = 0.0;
        for (Py_ssize_t k = 0; k < n; ++k) a += P[i * n + k] * B[k * m + c];
        PB[i * m + c] = a;
      }
    for (Py_ssize_t r = 0; r < m; ++r)
      for (Py_ssize_t c = 0; c < m; ++c) {
        double a = R[r * m + c];
        for (Py_ssize_t k = 0; k < n; ++k) a += B[k * m + r] * PB[k * m + c];
        S[r * m + c] = a;
      }
    for (Py_ssize_t r = 0; r < m; ++r) {
      for (Py_ssize_t c = 0; c < n; ++c) {
        double a = 0.0;
        for (Py_ssize_t k = 0; k < n; ++k) a += PB[k * m + r] * A[k * n + c];
        W[r * n + c] = a;
      }
      double b = 0.0;
      for (Py_ssize_t k = 0; k < n; ++k) b += B[k * m + r] * p[k];
      Bp[r] = b;
    }
    // Cholesky of the symmetric part of S (lower, in place), then Kt = S^-1 W, kt = S^-1 Bp
    for (Py_ssize_t r = 0; r < m && ok; ++r)
      for (Py_ssize_t c = 0; c <= r; ++c) {
        double a = 0.5 * (S[r * m + c] + S[c * m + r]);
        for (Py_ssize_t k = 0; k < c; ++k) a -= S[r * m + k] * S[c * m + k];
        if (r == c) {
          if (!(a > 0.0)) {
            ok = false;
            break;
          }
          S[r * m + r] = std::sqrt(a);
        } else {
          S[r * m + c] = a / S[c * m + c];
        }
      }
    if (!ok) break;
    auto solve = [&](double* x, Py_ssize_t stride, Py_ssize_t col) {  // S x = rhs, in place
      for (Py_ssize_t r = 0; r < m; ++r) {
        double a = x[r * stride + col];
        for (Py_ssize_t k = 0; k < r; ++k) a -= S[r * m + k] * x[k * stride + col];
        x[r * stride + col] = a / S[r * m + r];
      }
      for (Py_ssize_t r = m - 1; r >= 0; --r) {
        double a = x[r * stride + col];
        for (Py_ssize_t k = r + 1; k < m; ++k) a -= S[k * m + r] * x[k * stride + col];
        x[r * stride + col] = a / S[r * m + r];
      }
    };
    Kt = W;
    for (Py_ssize_t c = 0; c < n; ++c) solve(Kt.data(), n, c);
    kt = Bp;
    solve(kt.data(), 1, 0);
    if (tau == 0) {
      for (Py_ssize_t r = 0; r < m; ++r) {
        double a = kt[r];
        for (Py_ssize_t k = 0; k < n; ++k) a -= Kt[r * n + k] * xi0[k];
        u[r] = a;
      }
      break;
    }
    // Acl = A - B Kt; P_tau = Q + A^T P Acl (symmetrised); p_tau = Q mu + Acl^T p
    for (Py_ssize_t i = 0; i < n; ++i)
      for (Py_ssize_t j = 0; j < n; ++j) {
        double a = A[i * n + j];
        for (Py_ssize_t c = 0; c < m; ++c) a -= B[i * m + c] * Kt[c * n + j];
        Acl[i * n + j] = a;
      }
    for (Py_ssize_t i = 0; i < n; ++i)
      for (Py_ssize_t j = 0; j < n; ++j) {
        double a = 0.0;
        for (Py_ssize_t k = 0; k < n; ++k) a += P[i * n + k] * Acl[k * n + j];
        T1[i * n + j] = a;
      }
    const double* Qt = Q + (tau - 1) * n * n;
    const double* mt = mu + (tau - 1) * n;
    for (Py_ssize_t i = 0; i < n; ++i)
      for (Py_ssize_t j = 0; j < n; ++j) {
        double a = Qt[i * n + j];
        for (Py_ssize_t k = 0; k < n; ++k) a += A[k * n + i] * T1[k * n + j];
        Pn[i * n + j] = a;
      }
    for (Py_ssize_t i = 0; i < n; ++i)
      for (Py_ssize_t j = 0; j < n; ++j) P[i * n + j] = 0.5 * (Pn[i * n + j] + Pn[j * n + i]);
    for (Py_ssize_t i = 0; i < n; ++i) {
      double a = 0.0;
      for (Py_ssize_t k = 0; k < n; ++k) a += Qt[i * n + k] * mt[k] + Acl[k * n + i] * p[k];
      pn[i] = a;
    }
    p = pn;
  }
  for (int k = 0; k < 7; ++k) PyBuffer_Release(&v[k]);
  if (!ok) {
    PyErr_SetString(PyExc_ValueError,
                    "lqt_first: R + B^T P B is not positive definite (R must be)");
    return nullptr;
  }
  Py_RETURN_NONE;
}

// spd_inverse(S (H n n), out (H n n, written)): the inverses of H symmetric positive definite
// matrices by Cholesky (the tracker's precisions of its moment-matched covariances; numpy's
// batched inv costs ~5 us a 14 x 14 matrix in call and LU overhead). Each inverse is
// symmetrised. ValueError naming the first matrix that is not positive definite.
static PyObject* SpdInverse(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 2) {
    PyErr_SetString(PyExc_TypeError, "spd_inverse(S, out)");
    return nullptr;
  }
  const Py_ssize_t H = PyObject_Length(args[0]);
  if (H < 0) return nullptr;
  Py_buffer vs, vo;
  if (PyObject_GetBuffer(args[0], &vs, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return nullptr;
  const Py_ssize_t nn = H > 0 ? vs.len / static_cast<Py_ssize_t>(sizeof(double)) / H : 0;
  Py_ssize_t n = 0;
  while ((n + 1) * (n + 1) <= nn) ++n;
  PyBuffer_Release(&vs);
  if (H == 0 || n * n != nn) {
    PyErr_SetString(PyExc_ValueError, "spd_inverse: S must be (H, n, n) float64, H >= 1");
    return nullptr;
  }
  if (!GetF64(args[0], H * n * n, false, "S", &vs)) return nullptr;
  if (!GetF64(args[1], H * n * n, true, "out", &vo)) {
    PyBuffer_Release(&vs);
    return nullptr;
  }
  const double* S = static_cast<const double*>(vs.buf);
  double* out = static_cast<double*>(vo.buf);
  std::vector<double> L(n * n), Li(n * n);
  Py_ssize_t bad = -1;
  for (Py_ssize_t t = 0; t < H && bad < 0; ++t) {
    const double* A = S + t * n * n;
    std::fill(L.begin(), L.end(), 0.0);
    for (Py_ssize_t r = 0; r < n && bad < 0; ++r)
      for (Py_ssize_t c = 0; c <= r; ++c) {
        double a = 0.5 * (A[r * n + c] + A[c * n + r]);
        for (Py_ssize_t k = 0; k < c; ++k) a -= L[r * n + k] * L[c * n + k];
        if (r == c) {
          if (!(a > 0.0)) {
            bad = t;
            break;
          }
          L[r * n + r] = std::sqrt(a);
        } else {
          L[r * n + c] = a / L[c * n + c];
        }
      }
    if (bad >= 0) break;
    // Li = L^-1 (lower), then S^-1 = Li^T Li
    std::fill(Li.begin(), Li.end(), 0.0);
    for (Py_ssize_t c = 0; c < n; ++c) {
      Li[c * n + c] = 1.0 / L[c * n + c];
      for (Py_ssize_t r = c + 1; r < n; ++r) {
        double a = 0.0;
        for (Py_ssize_t k = c; k < r; ++k) a -= L[r * n + k] * Li[k * n + c];
        Li[r * n + c] = a / L[r * n + r];
      }
    }
    double* O = out + t * n * n;
    for (Py_ssize_t i = 0; i < n; ++i)
      for (Py_ssize_t j = 0; j <= i; ++j) {
        double a = 0.0;
        for (Py_ssize_t k = i; k < n; ++k) a += Li[k * n + i] * Li[k * n + j];
        O[i * n + j] = a;
        O[j * n + i] = a;
      }
  }
  PyBuffer_Release(&vs);
  PyBuffer_Release(&vo);
  if (bad >= 0) {
    PyErr_Format(PyExc_ValueError, "spd_inverse: matrix %zd is not positive definite", bad);
    return nullptr;
  }
  Py_RETURN_NONE;
}

// online_run(state, lb (T K), h (T K, written)) -> number of rows filtered before the first
// one that no state can explain (T when there is none): online_step over a whole sequence,
// without a Python call per row (HSMM.forward). Rows from the lost one on are left as they
// were.
static PyObject* OnlineRun(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  FlushDenormals ftz;
  Online* on = nargs == 3 ? GetOnline(args[0]) : nullptr;
  if (on == nullptr) {
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_TypeError, "online_run(state, lb, h)");
    return nullptr;
  }
  const int64_t K = on->K;
  const Py_ssize_t n = PyObject_Length(args[1]);
  if (n < 0) return nullptr;
  Py_buffer vl, vh;
  if (!GetF64(args[1], n * K, false, "lb", &vl)) return nullptr;
  if (!GetF64(args[2], n * K, true, "h", &vh)) {
    PyBuffer_Release(&vl);
    return nullptr;
  }
  const double* lb = static_cast<const double*>(vl.buf);
  double* h = static_cast<double*>(vh.buf);
  Py_ssize_t t = 0;
  for (; t < n; ++t) {
    const double ell = ForwardStep(lb + t * K, on->trans.data(), on->tb, K, on->Dm, &on->st,
                                   on->a.data(), on->o.data());
    double so = 0.0;
    for (int64_t i = 0; i < K; ++i) so += on->o[i];
    if (!(so > 0.0) || !(ell > -kInf)) break;
    for (int64_t i = 0; i < K; ++i) h[t * K + i] = on->o[i] / so;
  }
  PyBuffer_Release(&vl);
  PyBuffer_Release(&vh);
  return PyLong_FromSsize_t(t);
}

// The whole control tick of an online regressor (hsmmgmr.models.online.OnlineRegressor.step
// on the compiled backend): the K Gaussian log-densities of the input (the arithmetic of
// _gaussian.whitened_log_density), one ForwardStep and the regression of eq. 20 written as
// y = h b + (sum_i h_i G_i) x. One call instead of a dozen numpy calls per tick; numpy's
// version of the same three steps is the fallback and the reference (tested to 1e-12).
namespace {

constexpr const char* kRegName = "hsmmgmr.models._hsmm_kernel.Regression";

struct Regression {
  int64_t K = 0, Din = 0, Dout = 0, D = 0;  // D: the model's full row size
  std::vector<int64_t> dims;                 // (Din) the input columns of a full row
  std::vector<double> centre, W, W_mu, cst, b, G, x, dx, lb;  // x, dx, lb: scratch
};

void RegressionFree(PyObject* cap) {
  delete static_cast<Regression*>(PyCapsule_GetPointer(cap, kRegName));
}

bool CopyF64(PyObject* obj, Py_ssize_t n, const char* what, std::vector<double>* out) {
  Py_buffer v;
  if (!GetF64(obj, n, false, what, &v)) return false;
  const double* p = static_cast<const double*>(v.buf);
  out->assign(p, p + n);
  PyBuffer_Release(&v);
  return true;
}

}  // namespace

// regression_new(D, dims (sequence of Din ints), centre (Din), W (K Din, Din), W_mu (K Din),
//                const (K), b (K, Dout), G (K, Dout Din)) -> regression (copies of the tables)
static PyObject* RegressionNew(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  if (nargs != 8) {
    PyErr_SetString(PyExc_TypeError, "regression_new(D, dims, centre, W, W_mu, const, b, G)");
    return nullptr;
  }
  const long long D = PyLong_AsLongLong(args[0]);
  if (PyErr_Occurred()) return nullptr;
  PyObject* seq = PySequence_Fast(args[1], "regression_new: dims must be a sequence of ints");
  if (seq == nullptr) return nullptr;
  auto* r = new Regression();
  r->D = D;
  const Py_ssize_t Din = PySequence_Fast_GET_SIZE(seq);
  for (Py_ssize_t j = 0; j < Din; ++j) {
    const long long d = PyLong_AsLongLong(PySequence_Fast_GET_ITEM(seq, j));
    if ((d == -1 && PyErr_Occurred()) || d < 0 || d >= D) {
      if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "regression_new: dims out of range");
      Py_DECREF(seq);
      delete r;
      return nullptr;
    }
    r->dims.push_back(d);
  }
  Py_DECREF(seq);
  r->Din = Din;
  const Py_ssize_t K = PyObject_Length(args[5]);
  Py_ssize_t nb = -1;  // K Dout values: the size of b's buffer
  {
    Py_buffer vb;
    if (PyObject_GetBuffer(args[6], &vb, PyBUF_C_CONTIGUOUS) == 0) {
      nb = vb.len / 8;
      PyBuffer_Release(&vb);
    }
  }
  if (K < 1 || Din < 1 || nb < 0) {
    if (!PyErr_Occurred()) PyErr_SetString(PyExc_ValueError, "regression_new: empty tables");
    delete r;
    return nullptr;
  }
  r->K = K;
  r->Dout = nb / K;
  if (!CopyF64(args[2], Din, "centre", &r->centre) ||
      !CopyF64(args[3], K * Din * Din, "W", &r->W) ||
      !CopyF64(args[4], K * Din, "W_mu", &r->W_mu) || !CopyF64(args[5], K, "const", &r->cst) ||
      !CopyF64(args[6], K * r->Dout, "b", &r->b) ||
      !CopyF64(args[7], K * r->Dout * Din, "G", &r->G)) {
    delete r;
    return nullptr;
  }
  r->x.assign(Din, 0.0);
  r->dx.assign(Din, 0.0);
  r->lb.assign(K, 0.0);
  PyObject* cap = PyCapsule_New(r, kRegName, RegressionFree);
  if (cap == nullptr) delete r;
  return cap;
}

// online_regress(state, regression, x (Din or D), h (K, written), y (Dout, written))
//   -> log p(z_t | z_{1:t-1}) (-inf, h all 0 and y untouched when no state explains z_t), or
//   None when x has neither size or a value that is not finite: then nothing has changed and
//   the caller names the fault.
static PyObject* OnlineRegress(PyObject*, PyObject* const* args, Py_ssize_t nargs) {
  FlushDenormals ftz;
  Online* on = nargs == 5 ? GetOnline(args[0]) : nullptr;
  auto* r = nargs == 5 ? static_cast<Regression*>(PyCapsule_GetPointer(args[1], kRegName))
                       : nullptr;
  if (on == nullptr || r == nullptr) {
    if (!PyErr_Occurred())
      PyErr_SetString(PyExc_TypeError, "online_regress(state, regression, x, h, y)");
    return nullptr;
  }
  if (r->K != on->K) {
    PyErr_SetString(PyExc_ValueError, "online_regress: the regression is for another model");
    return nullptr;
  }
  const int64_t K = r->K, Din = r->Din, Dout = r->Dout;
  Py_buffer vx;
  if (PyObject_GetBuffer(args[2], &vx, PyBUF_C_CONTIGUOUS | PyBUF_FORMAT) < 0) return nullptr;
  const bool f64 = vx.itemsize == 8 && vx.format != nullptr && std::string(vx.format) == "d";
  const Py_ssize_t n = f64 ? vx.len / 8 : -1;
  const double* px = static_cast<const double*>(vx.buf);
  double* x = r->x.data();
  bool ok = n == Din || n == r->D;
  if (ok) {
    for (int64_t j = 0; j < Din; ++j) {
      x[j] = n == Din ? px[j] : px[r->dims[j]];
      ok = ok && std::isfinite(x[j]);
    }
  }
  PyBuffer_Release(&vx);
  if (!ok) Py_RETURN_NONE;
  Py_buffer vh, vy;
  if (!GetF64(args[3], K, true, "h", &vh)) return nullptr;
  if (!GetF64(args[4], Dout, true, "y", &vy)) {
    PyBuffer_Release(&vh);
    return nullptr;
  }
  double* h = static_cast<double*>(vh.buf);
  double* y = static_cast<double*>(vy.buf);
  // log N(x; mu_k, Sigma_k) = const_k - 0.5 |W_k (x - c) - W_k (mu_k - c)|^2
  double* d = r->dx.data();
  for (int64_t j = 0; j < Din; ++j) d[j] = x[j] - r->centre[j];
  const double* W = r->W.data();
  for (int64_t k = 0; k < K; ++k) {
    double ss = 0.0;
    for (int64_t row = k * Din; row < (k + 1) * Din; ++row) {
      double v = 0.0;
      for (int64_t j = 0; j < Din; ++j) v += W[row * Din + j] * d[j];
      v -= r->W_mu[row];
      ss += v * v;
    }
    r->lb[k] = r->cst[k] - 0.5 * ss;
  }
  const double ell = ForwardStep(r->lb.data(), on->trans.data(), on->tb, K, on->Dm, &on->st,
                                 on->a.data(), on->o.data());
  double so = 0.0;
  for (int64_t i = 0; i < K; ++i) so += on->o[i];
  for (int64_t i = 0; i < K; ++i) h[i] = so > 0.0 ? on->o[i] / so : 0.0;
  if (so > 0.0) {
    // eq. 20: y = sum_i h_i b_i + (sum_i h_i G_i) x
    for (int64_t o = 0; o < Dout; ++o) {
      double acc = 0.0;
      for (int64_t i = 0; i < K; ++i) acc += h[i] * r->b[i * Dout + o];
      double gx = 0.0;
      for (int64_t j = 0; j < Din; ++j) {
        double g = 0.0;
        for (int64_t i = 0; i < K; ++i) g += h[i] * r->G[(i * Dout + o) * Din + j];
        gx += g * x[j];
      }
      y[o] = acc + gx;
    }
  }
  PyBuffer_Release(&vh);
  PyBuffer_Release(&vy);
  return PyFloat_FromDouble(so > 0.0 ? ell : -kInf);
}

static PyObject* SetThreads(PyObject*, PyObject* arg) {
  const long n = PyLong_AsLong(arg);
  if (n == -1 && PyErr_Occurred()) return nullptr;
  if (n < 1 || n > std::numeric_limits<int>::max()) {
    PyErr_SetString(PyExc_ValueError, "set_threads: n must be a positive int");
    return nullptr;
  }
  g_threads.store(static_cast<int>(n));
  Py_RETURN_NONE;
}

static PyObject* GetThreads(PyObject*, PyObject*) { return PyLong_FromLong(g_threads.load()); }

static PyObject* Handlers(PyObject*, PyObject*) {
  PyObject* d = PyDict_New();
  if (d == nullptr) return nullptr;
  PyObject* f = PyCapsule_New(reinterpret_cast<void*>(&HsmmForward), nullptr, nullptr);
  PyObject* b = PyCapsule_New(reinterpret_cast<void*>(&HsmmBackward), nullptr, nullptr);
  if (f == nullptr || b == nullptr || PyDict_SetItemString(d, "hsmmgmr_hsmm_forward", f) < 0 ||
      PyDict_SetItemString(d, "hsmmgmr_hsmm_backward", b) < 0) {
    Py_XDECREF(f);
    Py_XDECREF(b);
    Py_DECREF(d);
    return nullptr;
  }
  Py_DECREF(f);
  Py_DECREF(b);
  return d;
}

static PyObject* BuildInfo(PyObject*, PyObject*) {
  return Py_BuildValue("{s:s,s:i,s:i}", "jaxlib", HSMMGMR_JAXLIB_VERSION, "ffi_api_major",
                       XLA_FFI_API_MAJOR, "ffi_api_minor", XLA_FFI_API_MINOR);
}

static PyMethodDef kMethods[] = {
    {"handlers", Handlers, METH_NOARGS, "dict: target name -> PyCapsule of the FFI handler"},
    {"build_info", BuildInfo, METH_NOARGS, "dict: jaxlib / XLA FFI API version at build time"},
    {"set_threads", SetThreads, METH_O, "set_threads(n): threads of a batch call (>= 1)"},
    {"get_threads", GetThreads, METH_NOARGS, "threads of a batch call"},
    {"online_new", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(OnlineNew)),
     METH_FASTCALL, "online_new(K, d_max, init, trans, hazard, cont) -> state"},
    {"online_reset", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(OnlineReset)),
     METH_FASTCALL, "online_reset(state): start a new sequence"},
    {"online_step", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(OnlineStep)),
     METH_FASTCALL, "online_step(state, lb, h) -> log p(z_t | z_1..z_t-1); writes h"},
    {"online_predict", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(OnlinePredict)),
     METH_FASTCALL, "online_predict(state, out (n, K)): predicted occupancy, state unchanged"},
    {"lqt_first", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(LqtFirst)),
     METH_FASTCALL, "lqt_first(A, B, mu, Q, R, xi0, u): first LQT control (Riccati); writes u"},
    {"spd_inverse", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(SpdInverse)),
     METH_FASTCALL, "spd_inverse(S (H, n, n), out): inverses by Cholesky; writes out"},
    {"online_run", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(OnlineRun)),
     METH_FASTCALL, "online_run(state, lb (T, K), h (T, K)) -> rows filtered; writes h"},
    {"regression_new", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(RegressionNew)),
     METH_FASTCALL, "regression_new(D, dims, centre, W, W_mu, const, b, G) -> regression"},
    {"online_regress", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(OnlineRegress)),
     METH_FASTCALL, "online_regress(state, regression, x, h, y) -> ell or None; writes h, y"},
    {"online_save", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(OnlineSave)),
     METH_FASTCALL, "online_save(state) -> bytes (for pickling)"},
    {"online_load", reinterpret_cast<PyCFunction>(reinterpret_cast<void (*)()>(OnlineLoad)),
     METH_FASTCALL, "online_load(state, bytes): restore what online_save returned"},
    {nullptr, nullptr, 0, nullptr}};

static struct PyModuleDef kModule = {PyModuleDef_HEAD_INIT, "_hsmm_kernel",
                                     "Compiled HSMM forward/backward kernels (XLA FFI) and the online forward step.", -1,
                                     kMethods};

PyMODINIT_FUNC PyInit__hsmm_kernel(void) { return PyModule_Create(&kModule); }
