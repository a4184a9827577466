"""[5] Compiled fixed-step closed-loop simulation of plant + controller -> `SimResult`.

The closed loop is one CasADi SX expression: plant (``plant.py``) and control law
(``controller.py``), stepped by CasADi's explicit RK4 (`casadi.simpleRK`). The step
is generated as C and iterated by a small generated C loop (one call per run, not a
Python loop per step), compiled once per model structure and cached (``build.py``);
every numeric value (gains, uncertainty, friction, backlash) is a runtime parameter.

Two controller timings:

- continuous (``ts = 0``, the paper): u is re-evaluated at every RK4 stage and the
  surface integral z is a state of the ODE;
- sampled-data (``ts > 0``, as firmware runs it): u is computed from x_k once per
  period and held (zero-order hold); z is advanced by the controller's own update
  (exact nominal prediction or Euler); the plant is integrated in between.

Two quadrature states integrate u^2 and e^2, giving the sampling-independent
int u^2 dt and int e^2 dt.
"""

from __future__ import annotations

import ctypes
import dataclasses
import math
import warnings
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg

from hgdctl.config.design import Design
from hgdctl.control.controller import Controller
from hgdctl.control.nominal import NominalDesign, design_nominal
from hgdctl.core.cbuild import build_library, generate
from hgdctl.core.errors import HgdctlError
from hgdctl.model.plant import Plant

#: RK4's stability limit on the negative real axis, |lambda| h <= 2.785.
RK4_REAL_LIMIT = 2.785
#: Automatic step, accuracy: |lambda_max| h at x0 is kept at or below this.
AUTO_STEP_RATIO = 0.5
#: Automatic step, stability: |lambda_max| h along the run is kept at or below this (< 2.785).
AUTO_STABILITY_RATIO = 2.0
#: Automatic step: at most this many refinements after the first (pilot) run.
AUTO_STEP_REFINEMENTS = 3
#: A run whose |state| exceeds this is reported as diverged (rad, rad/s).
DIVERGENCE_BOUND = 1e9
#: The step check looks at the states up to this many times more often than the log.
DENSE_CHECK = 20
#: The automatic step is never refined below this (s); a loop that needs less is warned about.
MIN_AUTO_STEP = 1e-8
#: The automatic step never exceeds this (s).
MAX_AUTO_STEP = 1e-5


class CoarseStepWarning(UserWarning):
    """The fixed step is too coarse for the closed loop's fastest mode at x0."""


class SimulationError(HgdctlError):
    """The simulation cannot run (non-finite state, inconsistent timing)."""


@dataclass(frozen=True)
class SimResult:
    """A logged closed-loop run. Samples are taken every ``log_period``.

    Attributes
    ----------
    time : ndarray
        Log instants (s), shape (n,).
    states : ndarray
        x = [q_m, dq_m, q_l, dq_l] (rad, rad/s), shape (4, n).
    u, u0, u1 : ndarray
        Control voltage and its nominal and sliding parts (V), shape (n,).
    e : ndarray
        Transmission error q_m / r - q_l (rad), shape (n,).
    s : ndarray
        Sliding variable (units of the surface), shape (n,).
    z : ndarray
        Surface integral state, shape (n,).
    int_u2, int_e2 : float
        Integrals of u^2 (V^2 s) and e^2 (rad^2 s) over the run (quadrature states).
    dt : float
        RK4 step (s).
    ts : float
        Controller period (s), 0 for continuous time.
    log_period : float
        Logging period (s).
    status : str
        ``ok``, or ``diverged``: a non-finite state (the logs stop there) or
        |state| > `DIVERGENCE_BOUND`.
    rho_h : float
        Largest |lambda| dt of the closed-loop Jacobian over the logged states (RK4 is
        stable below 2.785); 0 when not checked (``warn=False`` with a fixed step).
    """

    time: np.ndarray
    states: np.ndarray
    u: np.ndarray
    u0: np.ndarray
    u1: np.ndarray
    e: np.ndarray
    s: np.ndarray
    z: np.ndarray
    int_u2: float
    int_e2: float
    dt: float
    ts: float
    log_period: float
    status: str = "ok"
    rho_h: float = 0.0
    name: str = ""
    meta: dict = field(default_factory=dict)

    @classmethod
    def from_logs(
        cls,
        W: np.ndarray,
        law: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray],
        gear_ratio: float,
        dt: float,
        ts: float,
        log_period: float,
        status: str = "ok",
        rho_h: float = 0.0,
        name: str = "",
    ) -> SimResult:
        """Build a result from the logged loop state W = [x; z; int u^2; int e^2] (7 x n) and (u, s, u0, u1)."""
        u, s, u0, u1 = law
        n = W.shape[1]
        return cls(
            time=np.arange(n) * log_period,
            states=W[:4],
            u=u,
            u0=u0,
            u1=u1,
            e=W[0] / gear_ratio - W[2],
            s=s,
            z=W[4],
            int_u2=float(W[5, -1]),
            int_e2=float(W[6, -1]),
            dt=dt,
            ts=ts,
            log_period=log_period,
            status=status,
            rho_h=rho_h,
            name=name,
        )

    @property
    def outputs(self) -> np.ndarray:
        """The regulated output e (python-control naming)."""
        return self.e

    @property
    def inputs(self) -> np.ndarray:
        """The control input u (python-control naming)."""
        return self.u


_DRIVER = r"""
#include <math.h>
#include <string.h>

static int hgd_finite(const double* v, int n) {
  for (int i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
  return 1;
}

/* Continuous controller: NSUB RK4 steps of the closed loop per log interval. */
static void hgd_log_law(const double* w, const double* pc, double* out,
                        const casadi_real** arg, casadi_real** res, casadi_int* iw, casadi_real* work) {
  arg[0] = w; arg[1] = w + 4; arg[2] = pc;
  res[0] = out; res[1] = out + 2; res[2] = out + 3; res[3] = out + 1;  /* u, s, u0, u1 */
  ctrl_law(arg, res, iw, work, 0);
}

int hgd_run_cont(const double* w0, const double* p, const double* dphi, long n_log, long n_sub,
                 double h, double* W, double* L) {
  double w[NW], wn[NW], pe[NPC + 1];
  const casadi_real* arg[SZ_ARG]; casadi_real* res[SZ_RES];
  casadi_int iw[SZ_IW + 1]; casadi_real work[SZ_W + 1];
  memcpy(pe, p, sizeof(double) * NPC);
  memcpy(w, w0, sizeof(w)); memcpy(W, w0, sizeof(w));
  hgd_log_law(w, p + NPP, L, arg, res, iw, work);
  for (long k = 0; k < n_log; ++k) {
    pe[NPC] = dphi[k];
    for (long i = 0; i < n_sub; ++i) {
      arg[0] = w; arg[1] = pe; arg[2] = &h; res[0] = wn;
      cl_step(arg, res, iw, work, 0);
      memcpy(w, wn, sizeof(w));
    }
    memcpy(W + (k + 1) * NW, w, sizeof(w));
    if (!hgd_finite(w, NW)) return (int)(k + 1);
    hgd_log_law(w, p + NPP, L + 4 * (k + 1), arg, res, iw, work);
  }
  return 0;
}

/* Jacobians (5 x 5, column-major) of the continuous closed loop at n logged states W (n x NW). */
int hgd_jacobians(const double* W, long n, const double* p, double* J) {
  double pe[NPC + 1];
  const casadi_real* arg[SZ_ARG]; casadi_real* res[SZ_RES];
  casadi_int iw[SZ_IW + 1]; casadi_real work[SZ_W + 1];
  memcpy(pe, p, sizeof(double) * NPC);
  pe[NPC] = 0.0;
  for (long k = 0; k < n; ++k) {
    arg[0] = W + k * NW; arg[1] = pe; res[0] = J + 25 * k;
    cl_jac(arg, res, iw, work, 0);
  }
  return 0;
}

/* Sampled-data controller: M samples per log interval, NSUB plant steps per sample. */
int hgd_run_sampled(const double* w0, const double* p, const double* dphi, long n_log, long m,
                    long n_sub, double h, double* W, double* L) {
  double x[NXQ], xn[NXQ], pe[NPP + 2], z = w0[4], out[5];
  const casadi_real* arg[SZ_ARG]; casadi_real* res[SZ_RES];
  casadi_int iw[SZ_IW + 1]; casadi_real work[SZ_W + 1];
  memcpy(pe, p, sizeof(double) * NPP);
  x[0] = w0[0]; x[1] = w0[1]; x[2] = w0[2]; x[3] = w0[3]; x[4] = w0[5]; x[5] = w0[6];
  memcpy(W, w0, sizeof(double) * NW);
  for (long k = 0; k <= n_log; ++k) {
    for (long j = 0; j < m; ++j) {
      arg[0] = x; arg[1] = &z; arg[2] = p + NPP;
      for (int o = 0; o < 5; ++o) res[o] = out + o;
      ctrl_step(arg, res, iw, work, 0);
      if (j == 0) { L[4 * k] = out[0]; L[4 * k + 1] = out[2]; L[4 * k + 2] = out[3]; L[4 * k + 3] = out[4]; }
      if (k == n_log) return 0;
      pe[NPP] = dphi[k]; pe[NPP + 1] = out[0];
      for (long i = 0; i < n_sub; ++i) {
        arg[0] = x; arg[1] = pe; arg[2] = &h; res[0] = xn;
        plant_step(arg, res, iw, work, 0);
        memcpy(x, xn, sizeof(x));
      }
      z = out[1];
    }
    double* wk = W + (k + 1) * NW;
    wk[0] = x[0]; wk[1] = x[1]; wk[2] = x[2]; wk[3] = x[3]; wk[4] = z; wk[5] = x[4]; wk[6] = x[5];
    if (!hgd_finite(wk, NW)) return (int)(k + 1);
  }
  return 0;
}
"""

_DBL = ctypes.POINTER(ctypes.c_double)


def _ptr(a: np.ndarray) -> ctypes._Pointer:
    return a.ctypes.data_as(_DBL)


class ClosedLoop:
    """Plant + controller of a design, symbolic and compiled.

    Parameters
    ----------
    design : Design
        The validated design.

    Attributes
    ----------
    plant : Plant
    nominal : NominalDesign
    controller : Controller
    """

    def __init__(self, design: Design) -> None:
        self.design = design
        self.plant = Plant(design.plant)
        self.nominal: NominalDesign = design_nominal(design.nominal, self.plant.nominal_ss(), design.source)
        self.controller = Controller(
            design.controller,
            self.nominal,
            self.plant.A,
            self.plant.B,
            np.array(design.nominal.C),
            ts=design.simulation.ts,
            source=design.source,
        )
        self.n_plant = self.plant.params.sym.numel()
        self.n_ctrl = self.controller.params.sym.numel()
        self._lib: ctypes.CDLL | None = None
        self._build_symbolic()

    # -- symbolic closed loop ------------------------------------------------------
    def _build_symbolic(self) -> None:
        pl, ct = self.plant, self.controller
        fplant = pl.function()
        law, der = ct.function("law"), ct.function("derivative")
        pp, pc = pl.params.sym, ct.params.sym
        w = ca.SX.sym("w", 7)
        dphi = ca.SX.sym("dphi")
        x, z = w[:4], w[4]
        u, *_ = law(x, z, pc)
        e = pl.error(x)
        wdot = ca.vertcat(fplant(x, u, dphi, pp), der(x, z, pc), u**2, e**2)
        # In the loop the controller's model is the plant's nominal (A, B): share the symbols so
        # that A x is computed once per stage (the controller's own A, B entries are unused here).
        same = [(ct.params.symbol(k), pl.params.symbol(k)) for k in ("A", "B")]
        wdot = ca.substitute(wdot, ca.vertcat(*[a for a, _ in same]), ca.vertcat(*[b for _, b in same]))
        pe = ca.vertcat(pp, pc, dphi)
        self.rhs = ca.Function("cl_rhs", [w, pe], [wdot], ["w", "p"], ["wdot"])
        self.cl_step = ca.simpleRK(self.rhs, 1, 4).expand()
        # Held-input plant for the sampled-data loop: state [x, int u^2, int e^2].
        xq = ca.SX.sym("xq", 6)
        uh = ca.SX.sym("u")
        xqdot = ca.vertcat(fplant(xq[:4], uh, dphi, pp), uh**2, pl.error(xq[:4]) ** 2)
        self.plant_rhs = ca.Function("plant_rhs", [xq, ca.vertcat(pp, dphi, uh)], [xqdot])
        self.plant_step = ca.simpleRK(self.plant_rhs, 1, 4).expand()
        jac = ca.densify(ca.jacobian(wdot[:5], w[:5]))
        self.jacobian = ca.Function("cl_jac", [w, pe], [jac])

    @property
    def parameters(self) -> np.ndarray:
        """The design's numeric parameter vector [plant; controller]."""
        return np.concatenate([self.plant.params.values, self.controller.params.values])

    def parameters_with(self, plant: dict | None = None, controller: dict | None = None) -> np.ndarray:
        """Return the parameter vector with named plant/controller entries replaced."""
        return np.concatenate(
            [
                self.plant.params.with_values(**(plant or {})),
                self.controller.params.with_values(**(controller or {})),
            ]
        )

    def spectral_radius(self, x: np.ndarray, z: float, p: np.ndarray | None = None) -> float:
        """Largest |eigenvalue| of the continuous closed loop's Jacobian at (x, z) (1/s)."""
        p = self.parameters if p is None else p
        w = np.r_[x, z, 0.0, 0.0]
        jac = np.array(self.jacobian(w, np.r_[p, 0.0]))
        return float(np.max(np.abs(np.linalg.eigvals(jac))))

    def trajectory_radius(self, W: np.ndarray, p: np.ndarray | None = None) -> float:
        """Largest |eigenvalue| of the closed loop's Jacobian over logged loop states W (n x 7) (1/s)."""
        p = np.ascontiguousarray(self.parameters if p is None else p, dtype=float)
        W = np.ascontiguousarray(W, dtype=float)
        n = W.shape[0]
        J = np.zeros((n, 5, 5))
        self.library().hgd_jacobians(_ptr(W), n, _ptr(p), _ptr(J))
        jac = J.transpose(0, 2, 1)  # column-major blocks
        jac = jac[np.all(np.isfinite(jac), axis=(1, 2))]
        if jac.shape[0] == 0:
            return math.inf
        return _max_spectral_radius(jac)

    def auto_step(self, x0: np.ndarray, p: np.ndarray | None = None) -> float:
        """Accuracy step from the fastest mode at x0: |lambda| h <= AUTO_STEP_RATIO, at most MAX_AUTO_STEP.

        `run` then refines it so that |lambda| h <= AUTO_STABILITY_RATIO along the whole run.
        """
        p = self.parameters if p is None else p
        rho = self.spectral_radius(x0, float(self.controller.function("init")(x0, p[self.n_plant :])), p)
        return _nice_floor(min(MAX_AUTO_STEP, AUTO_STEP_RATIO / rho))

    # -- compiled run ----------------------------------------------------------------
    def library(self) -> ctypes.CDLL:
        """Return the compiled library of this closed loop (built once, cached on disk)."""
        if self._lib is None:
            fns = [
                _flatten("cl_step", self.cl_step),
                _flatten("ctrl_step", self.controller.function("step")),
                _flatten("plant_step", self.plant_step),
                _flatten("ctrl_law", self.controller.function("law")),
                _flatten("cl_jac", self.jacobian),
            ]
            sizes = {
                "SZ_ARG": max(f.sz_arg() for f in fns),
                "SZ_RES": max(f.sz_res() for f in fns),
                "SZ_IW": max(f.sz_iw() for f in fns),
                "SZ_W": max(f.sz_w() for f in fns),
                "NW": 7,
                "NXQ": 6,
                "NPC": self.n_plant + self.n_ctrl,
                "NPP": self.n_plant,
            }
            defines = "".join(f"#define {k} {v}\n" for k, v in sizes.items())
            source = generate(fns, "hgdsim") + defines + _DRIVER
            lib = build_library(source, "hgdsim")
            lib.hgd_run_cont.restype = ctypes.c_int
            lib.hgd_run_cont.argtypes = [_DBL, _DBL, _DBL, ctypes.c_long, ctypes.c_long, ctypes.c_double, _DBL, _DBL]
            lib.hgd_jacobians.restype = ctypes.c_int
            lib.hgd_jacobians.argtypes = [_DBL, ctypes.c_long, _DBL, _DBL]
            lib.hgd_run_sampled.restype = ctypes.c_int
            lib.hgd_run_sampled.argtypes = [
                _DBL,
                _DBL,
                _DBL,
                ctypes.c_long,
                ctypes.c_long,
                ctypes.c_long,
                ctypes.c_double,
                _DBL,
                _DBL,
            ]
            self._lib = lib
        return self._lib

    def timing(self, dt: float | None = None) -> tuple[float, int, int, int]:
        """Return (dt, n_log, samples per log, RK4 steps per sample or per log)."""
        sim = self.design.simulation
        n_log = round(sim.horizon / sim.log_period)
        if abs(n_log * sim.log_period - sim.horizon) > 1e-9 * sim.horizon:
            raise SimulationError(
                f"{self.design.source}: simulation.horizon: {sim.horizon:g} s is not a multiple of "
                f"simulation.log_period = {sim.log_period:g} s"
            )
        h = dt or sim.dt or self.auto_step(np.array(sim.x0))
        if sim.ts > 0:
            m = round(sim.log_period / sim.ts)
            n_sub = max(1, math.ceil(sim.ts / h - 1e-9))
            return sim.ts / n_sub, n_log, m, n_sub
        n_sub = max(1, math.ceil(sim.log_period / h - 1e-9))
        return sim.log_period / n_sub, n_log, 1, n_sub

    def run(
        self,
        p: np.ndarray | None = None,
        x0: np.ndarray | None = None,
        dt: float | None = None,
        dphi: np.ndarray | None = None,
        warn: bool = True,
    ) -> SimResult:
        """Simulate the closed loop and return the logged `SimResult`.

        Parameters
        ----------
        p : ndarray, optional
            Parameter vector (default: the design's, see `parameters_with`).
        x0 : ndarray, optional
            Initial state (default: ``simulation.x0``).
        dt : float, optional
            RK4 step (s); default ``simulation.dt``, or when that is 0 the automatic step:
            |lambda_max| dt <= AUTO_STEP_RATIO at x0, then halved-and-rerun until
            |lambda_max| dt <= AUTO_STABILITY_RATIO over the logged states of the run.
        dphi : ndarray, optional
            Delta phi per log interval (rad); default the seeded sequence of the design.
        warn : bool
            Check the finished run: emit `CoarseStepWarning` when |lambda_max| dt over its
            logged states exceeds RK4's stability limit 2.785.
        """
        sim = self.design.simulation
        p = np.ascontiguousarray(self.parameters if p is None else p, dtype=float)
        x0 = np.array(sim.x0 if x0 is None else x0, dtype=float)
        if not np.all(np.isfinite(x0)):
            raise SimulationError(f"{self.design.source}: simulation.x0: must be finite, got {x0.tolist()}")
        # The step check concerns the continuous loop; a sampled-data loop holds u between samples.
        auto = not (dt or sim.dt) and sim.ts == 0
        check = (warn or auto) and sim.ts == 0
        h, n_log, m, n_sub = self.timing(self.auto_step(x0, p) if auto else dt)
        if dphi is None:
            dphi = self.plant.dphi_sequence(n_log, sim.log_period)
        dphi = np.ascontiguousarray(dphi, dtype=float)
        result, dense = self._run(p, x0, dphi, h, n_log, m, n_sub, check)
        if not check:
            return result
        rho = self.trajectory_radius(dense, p)
        for _ in range(AUTO_STEP_REFINEMENTS if auto else 0):
            if rho * h <= AUTO_STABILITY_RATIO * (1 + 1e-9) or h <= MIN_AUTO_STEP * (1 + 1e-9):
                break
            # At most a factor 4 per refinement: an unstable pilot run can show spurious huge modes.
            h, n_log, m, n_sub = self.timing(_nice_floor(max(h / 4, AUTO_STABILITY_RATIO / rho, MIN_AUTO_STEP)))
            result, dense = self._run(p, x0, dphi, h, n_log, m, n_sub, check)
            rho = self.trajectory_radius(dense, p)
        result = dataclasses.replace(result, rho_h=rho * result.dt)
        if warn and result.rho_h > RK4_REAL_LIMIT:
            warnings.warn(
                f"{self.design.source}: dt = {result.dt:.3g} s is too coarse: |lambda_max| dt reaches "
                f"{result.rho_h:.3g} along the run, beyond RK4's stability limit {RK4_REAL_LIMIT}; use "
                f"simulation.dt <= {_nice_floor(AUTO_STABILITY_RATIO / rho):.2g} (or 0 to choose it)",
                CoarseStepWarning,
                stacklevel=2,
            )
        return result

    def _run(
        self, p: np.ndarray, x0: np.ndarray, dphi: np.ndarray, h: float, n_log: int, m: int, n_sub: int, dense: bool
    ) -> tuple[SimResult, np.ndarray]:
        """One compiled run; also return the loop states (n x 7) on a grid up to DENSE_CHECK times finer."""
        sim = self.design.simulation
        # Stiff episodes (x2 crossing 0 under QISMC) last far less than a log period: the
        # step check looks at the states on a finer grid of the same run.
        d = math.gcd(n_sub, DENSE_CHECK) if dense else 1
        nl, ns = n_log * d, n_sub // d
        z0 = float(self.controller.function("init")(x0, p[self.n_plant :]))
        w0 = np.ascontiguousarray(np.r_[x0, z0, 0.0, 0.0])
        W = np.zeros((nl + 1, 7))
        L = np.zeros((nl + 1, 4))  # u, s, u0, u1 at the log instants
        lib = self.library()
        if sim.ts > 0:
            code = lib.hgd_run_sampled(_ptr(w0), _ptr(p), _ptr(dphi), nl, m, ns, h, _ptr(W), _ptr(L))
        else:
            dp = np.ascontiguousarray(np.repeat(dphi, d))
            code = lib.hgd_run_cont(_ptr(w0), _ptr(p), _ptr(dp), nl, ns, h, _ptr(W), _ptr(L))
        n = nl + 1 if code == 0 else code
        fine = W[:n]
        W, L = fine[::d].T, L[:n:d]
        status = "ok" if code == 0 and np.max(np.abs(fine[:, :4])) <= DIVERGENCE_BOUND else "diverged"
        u, s, u0, u1 = L.T
        result = SimResult.from_logs(
            W, (u, s, u0, u1), self.plant.r, h, sim.ts, sim.log_period, status, 0.0, self.design.name
        )
        if code == 0 and d > 1:  # quadratures at the true end of the run
            result = dataclasses.replace(result, int_u2=float(fine[-1, 5]), int_e2=float(fine[-1, 6]))
        return result, fine


def _max_spectral_radius(jac: np.ndarray, chunk: int = 256) -> float:
    """Exact max over k of the spectral radius of jac[k] (n x m x m), computing few eigenvalues.

    rho(J) <= ||D^-1 J D||_inf for any diagonal D; with D balancing the first matrix the
    bound is tight, and matrices whose bound is below the best radius found are skipped.
    """
    _, (scale, _) = scipy.linalg.matrix_balance(jac[0], permute=False, separate=True)
    bound = np.max(np.sum(np.abs(jac * (scale[None, None, :] / scale[None, :, None])), axis=2), axis=1)
    order = np.argsort(-bound)
    best = 0.0
    for start in range(0, order.size, chunk):
        idx = order[start : start + chunk]
        if bound[idx[0]] <= best:
            break
        best = max(best, float(np.max(np.abs(np.linalg.eigvals(jac[idx])))))
    return best


def _flatten(name: str, f: ca.Function) -> ca.Function:
    """Return f as one SX function with common subexpressions merged (faster C)."""
    sym = f.sx_in()
    return ca.Function(name, sym, [ca.cse(o) for o in f.call(sym)], f.name_in(), f.name_out())


def _nice_floor(h: float) -> float:
    """Largest 1, 2 or 5 times a power of ten not above h."""
    exp = math.floor(math.log10(h))
    for mant in (5.0, 2.0, 1.0):
        if mant * 10**exp <= h * (1 + 1e-12):
            return mant * 10**exp
    return 10**exp  # pragma: no cover


_CACHE: dict[str, ClosedLoop] = {}


def closed_loop(design: Design) -> ClosedLoop:
    """Return the (cached) `ClosedLoop` of a design; designs differing only in values share code."""
    key = design.digest()
    if key not in _CACHE:
        _CACHE[key] = ClosedLoop(design)
    return _CACHE[key]


def simulate(design: Design, dt: float | None = None) -> SimResult:
    """Simulate a design's closed loop (plant + controller) and return the logs.

    Parameters
    ----------
    design : Design
        A validated design (`hgdctl.load_design`).
    dt : float, optional
        RK4 step (s); default ``simulation.dt`` or, when that is 0, the step chosen
        from the closed loop's largest Jacobian eigenvalue at x0.

    Returns
    -------
    SimResult
    """
    return closed_loop(design).run(dt=dt)
