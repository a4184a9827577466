"""The QISMC conditions (31), (33), (35), (36) as CasADi SX expressions of the law itself.

From the controller's own s, ds/dt and b(x) (`Controller.terms`) and the plant's pieces
(`Plant.terms`), with the parameters fixed at their values:

- grad s = ds/dx and its Hessian H (constant for a quadratic surface: H = P, whatever P is);
- ds/dt along the plant with a free input u: its nominal part grad s (A x + g u) - dz/dt and the
  input part of its uncertainty grad s Delta g u ((15): Delta f + Delta g u); their u-derivatives
  are grad s g and grad s Delta g;
- b0(x) = b(x) - |grad s g|, the part of b that no input direction cancels (the paper's 1/delta,
  sigma + zeta0 ||x|| + zeta1 ||x||^2 for (19)), sigma = b0(0);
- Gamma of (26): (b - grad s g) / (b + grad s Delta g).

(33), (35) need lambda0, eta0 >= epsilon b0 / sigma; (36) needs eta1 >= (b0 / sigma) ||grad s|| / ||x||
[xi0 + xi1 ||x|| + (zeta0 + zeta1 ||x||)(beta0 + beta1 ||x||)], where ||grad s|| / ||x|| <= ||H||_2 (closed
form, attained along H's top singular vector). Their worst cases over the region come from
`hgdctl.analysis.worstcase`. Nothing here restates the law in numbers.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from hgdctl.control.controller import Controller
from hgdctl.core.errors import HgdctlError
from hgdctl.core.symbolic import norm
from hgdctl.model.base import PlantModel

#: ds/dt along the nominal flow equals b u1 (38) to this relative residual at the check points.
SDOT_RTOL = 1e-9


class ConditionError(HgdctlError):
    """The law's expressions do not have the structure the conditions need (named in the message)."""


@dataclass(frozen=True)
class SurfaceExpressions:
    """The law's expressions the conditions are made of, in the controller's x (parameters fixed)."""

    x: ca.SX
    grad_s: ca.SX
    """ds/dx (n x 1)."""
    hessian: np.ndarray
    """d^2 s / dx^2 (n x n, constant: the surface weight P)."""
    b: ca.SX
    b0: ca.SX
    """b(x) - |grad s g|."""
    sigma: float
    """b0(0)."""
    g_s: ca.SX
    """grad s g = d(ds/dt)/du of the nominal part."""
    dg_s: ca.SX
    """grad s Delta g = d(ds/dt)/du of the uncertain part."""
    gamma: ca.SX
    """Gamma of (26)."""
    sdot_nominal: ca.Function
    """(x, z, u) -> ds/dt along the nominal flow, with the law's dz/dt."""
    b_u1: ca.Function
    """(x, z) -> b(x) u1(x, z) of the law."""
    flow: ca.Function
    """(x, u) -> grad s (A x + g u): the size of the terms that cancel in ``sdot_nominal``."""


def derive(plant: PlantModel, ctrl: Controller, source: str = "<model>") -> SurfaceExpressions:
    """Return the condition expressions of a QISMC controller on its plant (module docstring)."""
    x, z, t = ctrl.x, ctrl.z, ctrl.terms
    pc = ca.SX(ca.DM(ctrl.params.values))

    def fixed(e: ca.SX) -> ca.SX:
        return ca.substitute(e, ctrl.params.sym, pc)

    s = fixed(t.s)
    grad = ca.gradient(s, x)
    if ca.depends_on(grad, z):
        raise ConditionError(f"{source}: the surface's gradient depends on its integral z; (36) needs s = q(x) - z")
    hess = ca.hessian(s, x)[0]
    if ca.depends_on(hess, x):
        raise ConditionError(f"{source}: the surface is not quadratic in x; (36) needs ||ds/dx|| <= ||H|| ||x||")
    n = plant.n
    H = np.array(ca.Function("H", [x], [hess])(np.zeros(n)), dtype=float)
    if np.any(np.array(ca.Function("g0", [x], [grad])(np.zeros(n)), dtype=float)):
        raise ConditionError(f"{source}: ds/dx is not 0 at x = 0; (36) needs ds/dx = H x")
    u = ca.SX.sym("u", plant.m)
    pp = ca.SX(ca.DM(plant.params.values))
    pieces = ca.Function(
        "pieces",
        [plant.x, plant.u, plant.d, plant.params.sym],
        [plant.terms.nominal, plant.terms.delta_b @ plant.u],
    )
    nominal, input_part = pieces(x, u, ca.SX.zeros(plant.nd), pp)
    zdot = fixed(t.zdot)
    sd_nom = ca.dot(grad, nominal) - zdot
    g_s, dg_s = ca.jacobian(sd_nom, u), ca.jacobian(ca.dot(grad, input_part), u)
    for what, e in (("grad s g", g_s), ("grad s Delta g", dg_s)):
        if ca.depends_on(e, u) or ca.depends_on(e, z):
            raise ConditionError(f"{source}: {what} depends on u or z; the plant must be affine in u")
    b = fixed(t.b)
    b0 = b - ca.fabs(g_s)
    sigma = float(ca.Function("s0", [x], [b0])(np.zeros(n)))
    return SurfaceExpressions(
        x=x,
        grad_s=grad,
        hessian=H,
        b=b,
        b0=b0,
        sigma=sigma,
        g_s=g_s,
        dg_s=dg_s,
        gamma=(b - g_s) / (b + dg_s),
        sdot_nominal=ca.Function("sdot_nominal", [x, z, u], [sd_nom]),
        b_u1=ca.Function("b_u1", [x, z], [fixed(t.b * t.u1)]),
        flow=ca.Function("flow", [x, u], [ca.dot(grad, nominal)]),
    )


def need_36(
    e: SurfaceExpressions, xi0: float, xi1: float, zeta0: float, zeta1: float, beta0: float, beta1: float
) -> ca.SX:
    """(b0 / sigma) [xi0 + xi1 ||x|| + (zeta0 + zeta1 ||x||)(beta0 + beta1 ||x||)]: (36) without ||H||."""
    r = norm(e.x)
    return e.b0 / e.sigma * (xi0 + xi1 * r + (zeta0 + zeta1 * r) * (beta0 + beta1 * r))


def sdot_residual(e: SurfaceExpressions, xs: np.ndarray, zs: np.ndarray, us: np.ndarray) -> float:
    """max |ds/dt_nominal(x, z, u_law) - b u1| at points, relative to the larger of |b u1|, |grad s (A x + g u)|
    and 1 (the (38) identity along the nominal flow; ``us`` the law's unclamped command there)."""
    k = xs.shape[1]
    a = np.array(e.sdot_nominal.map(k)(xs, zs[None, :], us[None, :])).ravel()
    want = np.array(e.b_u1.map(k)(xs, zs[None, :])).ravel()
    scale = np.maximum(np.maximum(1.0, np.abs(want)), np.abs(np.array(e.flow.map(k)(xs, us[None, :])).ravel()))
    return float(np.max(np.abs(a - want) / scale))
