"""``hgdctl bench``: speed measured as ratios against baselines run in the same process.

``bench sim`` times the paper's QISMC closed loop (0.2 s at dt = 1e-6 by default:
200 000 RK4 steps) three ways: hgdctl's compiled run, `control.input_output_response`
(RK45 at rtol 1e-8, the same CasADi right-hand side) and a plain hand-written C loop of
the same RK4 and model (`HANDWRITTEN_C`). Other stages add ``bench export`` and
``bench montecarlo``.
"""

from __future__ import annotations

import argparse
import ctypes
import importlib
import time

import numpy as np

from hgdctl.core.cbuild import build_library

#: The paper's QISMC closed loop written by hand: paper coefficients (51), linear stiffness,
#: dead-zone backlash of half-width j, Karnopp friction with the (52) polynomial on both
#: inertias, Delta A = da A, Delta B = db B, u = -K x - [lambda0 s + (eta0 + eta1 |x|) tanh(s/eps)] / b(x).
#: prm = [da, db, friction_scale, j, K0..K3, lambda0, eta0, eta1, eps, sigma].
HANDWRITTEN_C = r"""
#include <math.h>
#define R_GEAR 80.0
#define JM 6.82e-4
#define JL 2.35e-2
#define KS 5.4e5
#define P21 9.897e6
#define P22 69.9855
#define P23 7.918e8
#define P2U 148.188
#define P41 2.8723e5
#define P43 2.297e7
#define S1 1.5738e-6
#define S2 -3.7901e-4
#define S3 0.0720
#define SR 1.0388
#define VST 1e-6

static double karnopp(double v, double psi, double fc) {
  double fs = SR * fc;
  if (fabs(v) < VST) return fabs(psi) <= fs ? -psi : (psi > 0 ? -fs : fs);
  return v > 0 ? -fc : (v < 0 ? fc : 0.0);
}

static void rhs(const double* w, const double* prm, double* f) {
  const double x1 = w[0], x2 = w[1], x3 = w[2], x4 = w[3], z = w[4];
  const double da = prm[0], db = prm[1], fsc = prm[2], j = prm[3];
  double nx = sqrt(x1 * x1 + x2 * x2 + x3 * x3 + x4 * x4 + 1e-300);
  double s = 0.5 * (x1 * x1 + x2 * x2 + x3 * x3 + x4 * x4) - z;
  double xb = x2 * P2U;
  double b = prm[12] + fabs(xb);
  double u0 = -(prm[4] * x1 + prm[5] * x2 + prm[6] * x3 + prm[7] * x4);
  double u1 = -(prm[8] * s + (prm[9] + prm[10] * nx) * tanh(s / prm[11])) / b;
  double u = u0 + u1;
  double ax2 = -P21 * x1 - P22 * x2 + P23 * x3, ax4 = P41 * x1 - P43 * x3;
  double th = x1 / R_GEAR - x3, y = th;
  double dz = y > j ? y - j : (y < -j ? y + j : 0.0);
  double tnl = KS * (dz - th);
  double am = (1 + da) * ax2 + (1 + db) * P2U * u - tnl / JM;
  double al = (1 + da) * ax4 + tnl / JL;
  double fm = karnopp(x2, JM * am, fsc * (S1 * x1 * x1 + S2 * x1 + S3));
  double fl = karnopp(x4, JL * al, fsc * (S1 * x3 * x3 + S2 * x3 + S3));
  f[0] = (1 + da) * x2;
  f[1] = am + fm / JM;
  f[2] = (1 + da) * x4;
  f[3] = al + fl / JL;
  f[4] = x1 * x2 + x2 * (ax2 + P2U * u) + x3 * x4 + x4 * ax4 - b * u1;
  f[5] = u * u;
  f[6] = (x1 / R_GEAR - x3) * (x1 / R_GEAR - x3);
}

int hw_run(const double* w0, const double* prm, long n, double h, double* out) {
  double w[7], k1[7], k2[7], k3[7], k4[7], t[7];
  for (int i = 0; i < 7; ++i) w[i] = w0[i];
  for (long k = 0; k < n; ++k) {
    rhs(w, prm, k1);
    for (int i = 0; i < 7; ++i) t[i] = w[i] + 0.5 * h * k1[i];
    rhs(t, prm, k2);
    for (int i = 0; i < 7; ++i) t[i] = w[i] + 0.5 * h * k2[i];
    rhs(t, prm, k3);
    for (int i = 0; i < 7; ++i) t[i] = w[i] + h * k3[i];
    rhs(t, prm, k4);
    for (int i = 0; i < 7; ++i) w[i] += h / 6.0 * (k1[i] + 2 * k2[i] + 2 * k3[i] + k4[i]);
  }
  for (int i = 0; i < 7; ++i) out[i] = w[i];
  return 0;
}
"""

_DBL = ctypes.POINTER(ctypes.c_double)
#: Trajectories are compared at this time (s), before chaotic divergence sets in.
CHECK_TIME = 1e-3


def handwritten_library() -> ctypes.CDLL:
    """Return the compiled hand-written C closed loop (``hw_run(w0, prm, n, h, out)``)."""
    lib = build_library(HANDWRITTEN_C, "hgdhand")
    lib.hw_run.restype = ctypes.c_int
    lib.hw_run.argtypes = [_DBL, _DBL, ctypes.c_long, ctypes.c_double, _DBL]
    return lib


def handwritten_parameters(cl) -> np.ndarray:  # noqa: ANN001 - ClosedLoop
    """The hand-written loop's prm vector for a QISMC `ClosedLoop` built on the paper's model."""
    pl, ct = cl.plant.params, cl.controller.params
    return np.r_[
        pl.value("uncertainty_scale").ravel(),
        pl.value("uncertainty_b_scale").ravel(),
        pl.value("friction_scale").ravel(),
        pl.value("backlash_width").ravel(),
        ct.value("K").ravel(),
        ct.value("lambda0").ravel(),
        ct.value("eta0").ravel(),
        ct.value("eta1").ravel(),
        ct.value("epsilon").ravel(),
        ct.value("sigma").ravel(),
    ].astype(float)


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def bench_sim(args: argparse.Namespace) -> int:
    """Handle ``hgdctl bench sim``."""
    import control

    from hgdctl.app.reproduce import paper_design
    from hgdctl.sim.closedloop import closed_loop

    horizon, dt = args.horizon, args.dt
    design = paper_design("qismc").replace([f"simulation.horizon={horizon!r}", f"simulation.dt={dt!r}"])
    cl = closed_loop(design)
    x0 = np.array(design.simulation.x0)
    t = time.perf_counter()
    cl.run(warn=False)
    print(f"first call (generate + compile or load from cache): {time.perf_counter() - t:.3f} s")
    ours = _best(lambda: cl.run(warn=False), args.repeat)
    r = cl.run(warn=False)
    hw = handwritten_library()
    prm = handwritten_parameters(cl)
    w0 = np.r_[x0, cl.controller.init(x0), 0.0, 0.0]
    n = round(horizon / dt)
    out = np.zeros(7)
    hand = _best(
        lambda: hw.hw_run(w0.ctypes.data_as(_DBL), prm.ctypes.data_as(_DBL), n, dt, out.ctypes.data_as(_DBL)),
        args.repeat,
    )
    # The QISMC loop is chaotic after about 1 ms (README, Simulation): compare the trajectories before that.
    k_cmp = int(np.searchsorted(r.time, CHECK_TIME))
    hw.hw_run(
        w0.ctypes.data_as(_DBL), prm.ctypes.data_as(_DBL), round(r.time[k_cmp] / dt), dt, out.ctypes.data_as(_DBL)
    )
    scale = np.maximum(np.abs(r.states).max(axis=1), 1e-300)
    diff = np.max(np.abs(out[:4] - r.states[:, k_cmp]) / scale)
    print(f"hgdctl compiled run       : {ours * 1e3:8.2f} ms  ({n} RK4 steps, dt = {dt:g} s)")
    print(
        f"hand-written C RK4 loop   : {hand * 1e3:8.2f} ms  (same model; state difference at t = "
        f"{r.time[k_cmp]:g} s: {diff:.1e})"
    )
    print(f"ratio hgdctl / hand C     : {ours / hand:8.2f}   (target <= 2)")
    if args.skip_baseline:
        return 0
    p = np.r_[cl.parameters, 0.0]
    rhs = cl.rhs

    def upd(_t, w, _u, _params):
        return np.array(rhs(w, p)).ravel()

    sys = control.nlsys(upd, None, states=7, inputs=0, outputs=7, name="qismc_loop")
    t_eval = r.time
    print(f"control.input_output_response (RK45, rtol {args.rtol:g}) on the same right-hand side ...", flush=True)
    t = time.perf_counter()
    resp = control.input_output_response(
        sys, t_eval, 0, w0, solve_ivp_method="RK45", solve_ivp_kwargs={"rtol": args.rtol, "atol": 1e-10}
    )
    base = time.perf_counter() - t
    xb = np.asarray(resp.states)[:4, k_cmp]
    err = np.max(np.abs(xb - r.states[:, k_cmp]) / scale)
    print(
        f"input_output_response     : {base * 1e3:8.1f} ms  (state difference to hgdctl at t = "
        f"{r.time[k_cmp]:g} s: {err:.1e})"
    )
    print(f"speed-up over it          : {base / ours:8.0f}x  (target >= 300)")
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``bench`` with its ``sim`` subcommand and those other stages contribute."""
    p = sub.add_parser(
        "bench",
        help="speed benchmarks, printed as ratios against same-run baselines",
        description="Speed benchmarks; each prints ratios against baselines measured in the same run.",
    )
    bsub = p.add_subparsers(dest="bench", metavar="BENCH")
    bsub.required = True
    b = bsub.add_parser(
        "sim", help="compiled closed loop vs input_output_response and hand-written C", description=bench_sim.__doc__
    )
    b.add_argument("--horizon", type=float, default=0.2, help="simulated time (s), default %(default)s")
    b.add_argument("--dt", type=float, default=1e-6, help="RK4 step (s), default %(default)s")
    b.add_argument("--rtol", type=float, default=1e-8, help="RK45 relative tolerance of the baseline")
    b.add_argument("--repeat", type=int, default=5, help="timing repeats (best is kept)")
    b.add_argument("--skip-baseline", action="store_true", help="skip the slow input_output_response run")
    b.set_defaults(handler=bench_sim)
    for name in ("hgdctl.codegen.export", "hgdctl.campaigns.runner"):
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        if hasattr(module, "register_bench"):
            module.register_bench(bsub)
