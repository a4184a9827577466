"""[4] The control law u = u0 + u1 as one CasADi SX expression, continuous or sampled.

A `Controller` exposes the firmware shape ``init(x0) -> z0`` and
``step(t, x, z) -> (u, z_next)`` (one sample at period Ts), and the continuous-time
law ``law(x, z) -> (u, u0, u1, s)`` with ``derivative(x, z) -> dz/dt``. The same
symbolic expressions drive the simulator, the gain verifier and the C exporter.

Laws, with phi the switching function:

- ``none``:  u = u0 = -K x;
- ``smc``:   u = (CB)^-1 (-CAx - k s - eta phi(s)), s = C x;
- ``ismc``:  u = u0 - (GB)^-1 rho phi(s), G = (B'B)^-1 B';
- ``qismc``: u = u0 - b(x)^-1 [(lambda0 + lambda1 ||x||) s + (eta0 + eta1 ||x||) phi(s)].
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import control
import numpy as np

from hgdctl.config.design import ControllerSpec, DesignError
from hgdctl.control import surfaces as S
from hgdctl.control.nominal import SINGULAR_CB, NominalDesign
from hgdctl.core.symbolic import ParamSet, norm, switching

NX = 4


@dataclass(frozen=True)
class LawTerms:
    """The controller's expressions in the symbols x, z (and the parameters)."""

    u: ca.SX
    u0: ca.SX
    u1: ca.SX
    s: ca.SX
    zdot: ca.SX
    z_next: ca.SX
    z0: ca.SX
    b: ca.SX
    """b(x) of (19) for QISMC; 1 otherwise."""


class Controller:
    """A nominal law plus a sliding-mode layer, built symbolically once.

    Parameters
    ----------
    spec : ControllerSpec
        Kind, gains, switching function, sampled-data integration.
    nominal : NominalDesign
        The nominal gain K (u0 = -K x).
    A, B : ndarray
        The controller's nominal model.
    C : array_like
        SMC surface row (the paper's C).
    ts : float
        Sampling period (s) of `step`; 0 disables the sampled-data law.
    source : str
        Design file name for error messages.
    """

    def __init__(
        self,
        spec: ControllerSpec,
        nominal: NominalDesign,
        A: np.ndarray,
        B: np.ndarray,
        C: np.ndarray,
        ts: float = 0.0,
        source: str = "<design>",
    ) -> None:
        self.spec = spec
        self.nominal = nominal
        self.kind = spec.kind
        self.ts = ts
        C = np.asarray(C, dtype=float).reshape(1, -1)
        cb = (C @ B).item()
        if spec.kind == "smc" and abs(cb) < SINGULAR_CB:
            raise DesignError(source, "nominal.C", f"C B = {cb:.3g} is singular; the SMC law divides by it")
        G = np.linalg.solve(B.T @ B, B.T)
        if ts > 0:
            d = control.c2d(control.ss(A, B, np.eye(NX), 0), ts, "zoh")
            Ad, Bd = np.asarray(d.A), np.asarray(d.B)
        else:
            Ad, Bd = np.eye(NX), np.zeros((NX, 1))
        self.params = ps = ParamSet("ctrl")
        self._K = ps.add("K", nominal.K.reshape(-1))
        self._C = ps.add("C", C.reshape(-1))
        self._smc_k = ps.add("smc_k", spec.smc_k)
        self._smc_eta = ps.add("smc_eta", spec.smc_eta)
        self._G = ps.add("G", G.reshape(-1))
        self._rho = ps.add("ismc_rho", spec.ismc_rho)
        self._sigma = ps.add("sigma", spec.sigma)
        self._zeta0 = ps.add("zeta0", spec.zeta0)
        self._zeta1 = ps.add("zeta1", spec.zeta1)
        self._lambda0 = ps.add("lambda0", spec.lambda0)
        self._lambda1 = ps.add("lambda1", spec.lambda1)
        self._eta0 = ps.add("eta0", spec.eta0)
        self._eta1 = ps.add("eta1", spec.eta1)
        self._epsilon = ps.add("epsilon", spec.epsilon)
        self._model = S.SurfaceModel(
            A=ps.add("A", A, sparse=True),
            B=ps.add("B", B.reshape(-1), sparse=True),
            Ad=ps.add("Ad", Ad),
            Bd=ps.add("Bd", Bd.reshape(-1)),
            ts=ps.add("ts", ts),
        )
        self.x = ca.SX.sym("x", NX)
        self.z = ca.SX.sym("z")
        self.x0 = ca.SX.sym("x0", NX)
        self.terms = self._build(self.x, self.z, self.x0)
        self._fn: dict[str, ca.Function] = {}

    def _build(self, x: ca.SX, z: ca.SX, x0: ca.SX) -> LawTerms:
        sp, m = self.spec, self._model
        u0 = -ca.dot(self._K, x)
        one = ca.SX(1)
        if self.kind == "none":
            zero = ca.SX(0)
            return LawTerms(u=u0, u0=u0, u1=zero, s=zero, zdot=zero, z_next=z, z0=zero, b=one)
        if self.kind == "smc":
            C = self._C
            cb = ca.dot(C, m.B)
            s = S.smc_surface(x, C)
            u0 = (-ca.dot(C, m.A @ x) - self._smc_k * s) / cb
            u1 = -self._smc_eta * switching(s, sp.switching, self._epsilon) / cb
            zero = ca.SX(0)
            return LawTerms(u=u0 + u1, u0=u0, u1=u1, s=s, zdot=zero, z_next=z, z0=zero, b=one)
        if self.kind == "ismc":
            G = self._G
            s = S.ismc_surface(x, z, G)
            u1 = -self._rho * switching(s, sp.switching, self._epsilon) / ca.dot(G, m.B)
            u = u0 + u1
            return LawTerms(
                u=u,
                u0=u0,
                u1=u1,
                s=s,
                zdot=S.ismc_zdot(x, u0, G, m),
                z_next=S.ismc_znext(x, z, u, u0, u1, G, m, sp.integration),
                z0=S.ismc_z0(x0, G),
                b=one,
            )
        # QISMC
        b = S.b_qismc(x, m.B, self._sigma, self._zeta0, self._zeta1)
        s = S.qismc_surface(x, z)
        n = norm(x)
        u1 = (
            -(
                (self._lambda0 + self._lambda1 * n) * s
                + (self._eta0 + self._eta1 * n) * switching(s, sp.switching, self._epsilon)
            )
            / b
        )
        u = u0 + u1
        return LawTerms(
            u=u,
            u0=u0,
            u1=u1,
            s=s,
            zdot=S.qismc_zdot(x, u, b, u1, m),
            z_next=S.qismc_znext(x, z, u, b, u1, m, sp.integration),
            z0=S.qismc_z0(x0),
            b=b,
        )

    # -- CasADi functions, parameters as the last input -------------------------------
    def function(self, which: str) -> ca.Function:
        """Return a CasADi Function of the law with the parameters as last input.

        ``law``: (x, z, p) -> (u, u0, u1, s); ``derivative``: (x, z, p) -> zdot;
        ``step``: (x, z, p) -> (u, z_next, s, u0, u1); ``init``: (x0, p) -> z0.
        """
        if which not in self._fn:
            t, p = self.terms, self.params.sym
            x, z = self.x, self.z
            if which == "law":
                f = ca.Function("law", [x, z, p], [t.u, t.u0, t.u1, t.s], ["x", "z", "p"], ["u", "u0", "u1", "s"])
            elif which == "derivative":
                f = ca.Function("derivative", [x, z, p], [t.zdot], ["x", "z", "p"], ["zdot"])
            elif which == "step":
                f = ca.Function(
                    "step",
                    [x, z, p],
                    [t.u, t.z_next, t.s, t.u0, t.u1],
                    ["x", "z", "p"],
                    ["u", "z_next", "s", "u0", "u1"],
                )
            elif which == "init":
                f = ca.Function("init", [self.x0, p], [t.z0], ["x0", "p"], ["z0"])
            else:
                raise ValueError(which)
            self._fn[which] = f
        return self._fn[which]

    # -- numeric convenience (not for inner loops: each call costs ~20 us) ------------
    def init(self, x0: np.ndarray) -> float:
        """Return the initial surface integral z0 for the initial state x0."""
        return float(self.function("init")(x0, self.params.values))

    def step(self, t: float, x: np.ndarray, z: float) -> tuple[float, float]:
        """One controller sample at period Ts: return (u, z_next)."""
        if self.ts <= 0:
            raise ValueError("step needs a sampled-data controller (ts > 0)")
        u, z_next, *_ = self.function("step")(x, z, self.params.values)
        return float(u), float(z_next)
