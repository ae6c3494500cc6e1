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
// tensor. Per state the buffer is one contiguous row of Dm doubles, and each step is ONE pass
// over it (the shift, both reductions and the write fused), which the compiler vectorises
// (`omp simd` reductions, -fopenmp-simd: no OpenMP runtime). The normalisations are those of
// the JAX kernels, applied lazily: the forward buffer is stored before its per-step scale w_t
// and the scale is folded into the next step's pass; the backward buffer is renormalised every
// step by its maximum, folded into the next step's emission factor.

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "xla/ffi/api/ffi.h"

#define PY_SSIZE_T_CLEAN
#include <Python.h>

namespace ffi = xla::ffi;

namespace {

constexpr double kClip = 700.0;  // as _CLIP in _hsmm_ops.py: exp(700) ~ 1e304 stays finite
constexpr double kInf = std::numeric_limits<double>::infinity();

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

// The per-state passes below carry their reductions in kLanes independent partial sums: one
// accumulator would make each pass latency-bound on the floating-point add chain (the
// compiler may not reassociate without -ffast-math); the lanes vectorise.
constexpr int kLanes = 8;

// Forward pass over one state's row of n = Dm - 1 entries: x = F(d) cont(d);
// *ap = sum x, *ah = sum F(d) hazard(d+1) cont(d); Fn1[d] = x * wp.
inline void ForwardRow(const double* __restrict F, const double* __restrict c,
                       const double* __restrict hc, double* __restrict Fn1, int64_t n,
                       double wp, double* ap_out, double* ah_out) {
  double ap[kLanes] = {0.0}, ah[kLanes] = {0.0};
  int64_t d = 0;
  for (; d + kLanes <= n; d += kLanes) {
#pragma omp simd
    for (int j = 0; j < kLanes; ++j) {
      const double x = F[d + j] * c[d + j];
      ap[j] += x;
      ah[j] += F[d + j] * hc[d + j];
      Fn1[d + j] = x * wp;
    }
  }
  for (int j = 0; d < n; ++d, ++j) {
    const double x = F[d] * c[d];
    ap[j] += x;
    ah[j] += F[d] * hc[d];
    Fn1[d] = x * wp;
  }
  double sp = 0.0, sh = 0.0;
  for (int j = 0; j < kLanes; ++j) {
    sp += ap[j];
    sh += ah[j];
  }
  *ap_out = sp;
  *ah_out = sh;
}

// Backward pass over one state's row of n = Dm - 1 entries: q = bt H(e); *bs = sum p(e) q,
// N(e) += coef q, Hn1[e] = q, *mq = max q.
inline void BackwardRow(const double* __restrict H, const double* __restrict p,
                        double* __restrict N, double* __restrict Hn1, int64_t n, double bt,
                        double coef, double* bs_out, double* mq_out) {
  double bs[kLanes] = {0.0}, mq[kLanes] = {0.0};
  int64_t e = 0;
  for (; e + kLanes <= n; e += kLanes) {
#pragma omp simd
    for (int j = 0; j < kLanes; ++j) {
      const double q = bt * H[e + j];
      bs[j] += p[e + j] * q;
      N[e + j] += coef * q;
      Hn1[e + j] = q;
      mq[j] = std::max(mq[j], q);
    }
  }
  for (int j = 0; e < n; ++e, ++j) {
    const double q = bt * H[e];
    bs[j] += p[e] * q;
    N[e] += coef * q;
    Hn1[e] = q;
    mq[j] = std::max(mq[j], q);
  }
  double sb = 0.0, sm = 0.0;
  for (int j = 0; j < kLanes; ++j) {
    sb += bs[j];
    sm = std::max(sm, mq[j]);
  }
  *bs_out = sb;
  *mq_out = sm;
}

// ------------------------------------------------------------------------------------------
// Forward: F_t(d, i) shift recursion of _hsmm_ops.py, normalised every step.
// ------------------------------------------------------------------------------------------
// One demonstration. haz (K, Dm), cnt (K, Dm) with cnt[i*Dm + d] = cont(d+1 -> d+2) for
// d < Dm-1, hc = haz[d+1] * cnt[d]; Fa/Fb ping-pong buffers (K, Dm).
void ForwardOne(const double* lb_all, const double* init, const double* trans, const double* haz,
                const double* cnt, const double* hc, int64_t T, int64_t K, int64_t Dm,
                double* alpha_out, double* ell_out, double* occ_out, double* Fa, double* Fb,
                double* work) {
  double* s = work;            // start weights s_{t-1} (K)
  double* wprev = s + K;       // scale of the stored buffer not applied yet (K)
  double* pred = wprev + K;    // predicted occupancy (K)
  double* hsum = pred + K;     // hazard-weighted shifted buffer (K)
  double* bt = hsum + K;       // scaled emissions (K)
  std::fill(Fa, Fa + K * Dm, 0.0);
  for (int64_t i = 0; i < K; ++i) {
    s[i] = init[i];
    wprev[i] = 0.0;
  }
  double* F = Fa;
  double* Fn = Fb;
  for (int64_t t = 0; t < T; ++t) {
    const double* lb = lb_all + t * K;
    for (int64_t i = 0; i < K; ++i) {
      // shifted(d) = F_{t-1}(d-1) cont(d-1) for d >= 2 (F_{t-1} = wprev * stored row),
      // shifted(1) = s_{t-1}; pred = sum_d shifted; hsum = sum_d hazard(d) shifted(d)
      const double* Fi = F + i * Dm;
      const double* ci = cnt + i * Dm;
      const double* hci = hc + i * Dm;
      double* Fni = Fn + i * Dm;
      const double wp = wprev[i];
      double ap, ah;
      ForwardRow(Fi, ci, hci, Fni + 1, Dm - 1, wp, &ap, &ah);
      Fni[0] = s[i];
      pred[i] = s[i] + wp * ap;
      hsum[i] = haz[i * Dm] * s[i] + wp * ah;
    }
    // emission offset m_t = max_i (log b + log pred): c_t >= 1 (see _hsmm_ops.py)
    double m = -kInf, lbmax = -kInf;
    for (int64_t i = 0; i < K; ++i) {
      m = std::max(m, lb[i] + std::log(pred[i]));
      lbmax = std::max(lbmax, lb[i]);
    }
    if (!std::isfinite(m)) m = lbmax;
    double c = 0.0;
    for (int64_t i = 0; i < K; ++i) {
      bt[i] = std::exp(std::min(lb[i] - m, kClip));
      c += pred[i] * bt[i];
    }
    double* a = alpha_out + t * K;
    double* o = occ_out + t * K;
    for (int64_t i = 0; i < K; ++i) {
      const double w = c > 0.0 ? bt[i] / c : 0.0;
      wprev[i] = w;
      a[i] = w * hsum[i];
      o[i] = pred[i] * w;
    }
    ell_out[t] = std::log(c) + m;
    // s_t(i) = sum_j alpha_t(j) A[j, i]
    for (int64_t i = 0; i < K; ++i) s[i] = 0.0;
    for (int64_t j = 0; j < K; ++j) {
      const double aj = a[j];
      const double* Aj = trans + j * K;
      for (int64_t i = 0; i < K; ++i) s[i] += aj * Aj[i];
    }
    std::swap(F, Fn);
  }
}

ffi::Error ForwardImpl(ffi::Buffer<ffi::F64> logb, ffi::Buffer<ffi::F64> init,
                       ffi::Buffer<ffi::F64> trans, ffi::Buffer<ffi::F64> hazard,
                       ffi::Buffer<ffi::F64> cont, ffi::ResultBuffer<ffi::F64> alpha,
                       ffi::ResultBuffer<ffi::F64> ell, ffi::ResultBuffer<ffi::F64> occ) {
  Shape sh;
  ffi::Error err = GetShape(logb, init, trans, hazard, &sh);
  if (err.failure()) return err;
  const int64_t K = sh.K, Dm = sh.Dm, T = sh.T, M = sh.M;
  if (static_cast<int64_t>(cont.element_count()) != sh.nb * (Dm - 1) * K)
    return ffi::Error::InvalidArgument("hsmm forward: cont must be (..., d_max - 1, K)");
  std::vector<double> haz(K * Dm), cnt(K * Dm, 0.0), hc(K * Dm, 0.0), cbuf(K * Dm);
  std::vector<double> Fa(K * Dm), Fb(K * Dm), work(5 * K);
  for (int64_t b = 0; b < sh.nb; ++b) {
    StateMajor(hazard.typed_data() + b * Dm * K, Dm, K, haz.data());
    if (Dm > 1) {
      StateMajor(cont.typed_data() + b * (Dm - 1) * K, Dm - 1, K, cbuf.data());
      for (int64_t i = 0; i < K; ++i)
        for (int64_t d = 0; d < Dm - 1; ++d) {
          cnt[i * Dm + d] = cbuf[i * (Dm - 1) + d];
          hc[i * Dm + d] = haz[i * Dm + d + 1] * cnt[i * Dm + d];
        }
    }
    const double* in = init.typed_data() + b * K;
    const double* A = trans.typed_data() + b * K * K;
    for (int64_t m = 0; m < M; ++m) {
      const int64_t dm = b * M + m;
      ForwardOne(logb.typed_data() + dm * T * K, in, A, haz.data(), cnt.data(), hc.data(), T, K,
                 Dm, alpha->typed_data() + dm * T * K, ell->typed_data() + dm * T,
                 occ->typed_data() + dm * T * K, Fa.data(), Fb.data(), work.data());
    }
  }
  return ffi::Error::Success();
}

// ------------------------------------------------------------------------------------------
// Backward + expected statistics: H_t(e, i) recursion of _hsmm_ops.py.
// ------------------------------------------------------------------------------------------
// One demonstration of length L. p (K, Dm) state-major pmf. Outputs as in the header comment;
// scratch: Ha/Hb (K, Dm), N (K, Dm), endat (T, K), work.
void BackwardOne(const double* lb_all, int64_t L, const double* alpha, const double* ell,
                 const double* init, const double* A, const double* p, int64_t T, int64_t K,
                 int64_t Dm, double* logL_out, double* gamma, double* u0, double* xi,
                 double* dur, double* Ha, double* Hb, double* N, double* endat,
                 double* work) {
  double* bstar = work;       // (K)
  double* beta = bstar + K;   // (K)
  double* vnext = beta + K;   // v_{t+1} (K)
  double* shat = vnext + K;   // s_hat_t (K)
  double* unext = shat + K;   // u_{t+1} (K)
  std::fill(gamma, gamma + T * K, 0.0);
  std::fill(xi, xi + K * K, 0.0);
  std::fill(u0, u0 + K, 0.0);
  std::fill(dur, dur + 3 * K, 0.0);
  std::fill(N, N + K * Dm, 0.0);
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

  std::fill(Ha, Ha + K * Dm, 0.0);
  for (int64_t i = 0; i < K; ++i) Ha[i * Dm] = 1.0;  // H_L = [1, 0, ...]
  double* H = Ha;
  double* Hn = Hb;
  double dacc = 0.0;  // om_t - sum_{s>=t} ell_s (om: log-scale of the stored buffer)
  double lmx = 0.0;   // log of the norm of the stored buffer not applied yet
  double rmx = 1.0;   // its inverse
  for (int64_t t = L - 1; t >= 0; --t) {
    const double* lb = lb_all + t * K;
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
        const double* Aj = A + j * K;
        for (int64_t i = 0; i < K; ++i) shat[i] += ap[j] * Aj[i];
      }
    }
    double mx = 0.0;
    for (int64_t i = 0; i < K; ++i) {
      // Q(e) = b_t H_{t+1}(e) (segment of duration e+1 starting at row t), beta*_t = sum p Q,
      // N(e) += s_hat_t w_t Q(e), H_t(e+1) = Q(e)
      const double bti = std::exp(lb[i] - mB) * rmx;
      const double coef = shat[i] * w;
      const double* Hi = H + i * Dm;
      const double* pi_ = p + i * Dm;
      double* Ni = N + i * Dm;
      double* Hni = Hn + i * Dm;
      double bs, mq;
      BackwardRow(Hi, pi_, Ni, Hni + 1, Dm - 1, bti, coef, &bs, &mq);
      const double ql = bti * Hi[Dm - 1];
      bs += pi_[Dm - 1] * ql;
      Ni[Dm - 1] += coef * ql;
      bstar[i] = bs;
      mx = std::max(mx, mq);
    }
    for (int64_t j = 0; j < K; ++j) {
      double b = 0.0;
      const double* Aj = A + j * K;
      for (int64_t i = 0; i < K; ++i) b += Aj[i] * bstar[i];
      beta[j] = b;
      Hn[j * Dm] = b;
      mx = std::max(mx, b);
    }
    // segment starts s_hat u and ends alpha v_{t+1} (gamma by their cumulative sums below);
    // xi_raw[j, i] += alpha_{t}(j) u_{t+1}(i)
    const double* at = alpha + t * K;
    for (int64_t i = 0; i < K; ++i) {
      const double u = bstar[i] * w;
      gamma[t * K + i] = shat[i] * u;
      const double vn = (t == L - 1) ? endw : vnext[i];
      endat[t * K + i] = at[i] * vn;
      if (t < L - 1) {
        for (int64_t j = 0; j < K; ++j) xi[j * K + i] += at[j] * unext[i];
      }
      unext[i] = u;
      vnext[i] = beta[i] * w;
    }
    lmx = mx > 0.0 ? std::log(mx) : 0.0;
    rmx = mx > 0.0 ? 1.0 / mx : 1.0;
    std::swap(H, Hn);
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
  // duration moments sum_d d^k N_i(d), N_i(d) = p_i(d) sum_t s_hat_t w_t Q_t(d - 1)
  for (int64_t i = 0; i < K; ++i) {
    double m0 = 0.0, m1 = 0.0, m2 = 0.0;
    for (int64_t e = 0; e < Dm; ++e) {
      const double n = p[i * Dm + e] * N[i * Dm + e];
      const double d = static_cast<double>(e + 1);
      m0 += n;
      m1 += d * n;
      m2 += d * d * n;
    }
    dur[i] = m0;
    dur[K + i] = m1;
    dur[2 * K + i] = m2;
  }
}

ffi::Error BackwardImpl(ffi::Buffer<ffi::F64> logb, ffi::Buffer<ffi::S32> lengths,
                        ffi::Buffer<ffi::F64> alpha, ffi::Buffer<ffi::F64> ell,
                        ffi::Buffer<ffi::F64> init, ffi::Buffer<ffi::F64> trans,
                        ffi::Buffer<ffi::F64> pmf, ffi::ResultBuffer<ffi::F64> logL,
                        ffi::ResultBuffer<ffi::F64> gamma, ffi::ResultBuffer<ffi::F64> u0,
                        ffi::ResultBuffer<ffi::F64> xi, ffi::ResultBuffer<ffi::F64> dur) {
  Shape sh;
  ffi::Error err = GetShape(logb, init, trans, pmf, &sh);
  if (err.failure()) return err;
  const int64_t K = sh.K, Dm = sh.Dm, T = sh.T, M = sh.M;
  if (static_cast<int64_t>(lengths.element_count()) != sh.nb * M ||
      alpha.element_count() != logb.element_count() ||
      static_cast<int64_t>(ell.element_count()) != sh.nb * M * T)
    return ffi::Error::InvalidArgument("hsmm backward: lengths/alpha/ell do not match logb");
  std::vector<double> p(K * Dm), Ha(K * Dm), Hb(K * Dm), N(K * Dm), endat(T * K),
      work(5 * K);
  for (int64_t b = 0; b < sh.nb; ++b) {
    StateMajor(pmf.typed_data() + b * Dm * K, Dm, K, p.data());
    const double* in = init.typed_data() + b * K;
    const double* A = trans.typed_data() + b * K * K;
    for (int64_t m = 0; m < M; ++m) {
      const int64_t dm = b * M + m;
      BackwardOne(logb.typed_data() + dm * T * K, lengths.typed_data()[dm],
                  alpha.typed_data() + dm * T * K, ell.typed_data() + dm * T, in, A, p.data(), T,
                  K, Dm, logL->typed_data() + dm, gamma->typed_data() + dm * T * K,
                  u0->typed_data() + dm * K, xi->typed_data() + dm * K * K,
                  dur->typed_data() + dm * 3 * K, Ha.data(), Hb.data(), N.data(),
                  endat.data(), work.data());
    }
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
    {nullptr, nullptr, 0, nullptr}};

static struct PyModuleDef kModule = {PyModuleDef_HEAD_INIT, "_hsmm_kernel",
                                     "Compiled HSMM forward/backward kernels (XLA FFI).", -1,
                                     kMethods};

PyMODINIT_FUNC PyInit__hsmm_kernel(void) { return PyModule_Create(&kModule); }
