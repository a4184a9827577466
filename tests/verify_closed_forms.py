"""The closed forms of (31), (33)-(36) written by hand, the independent oracle of the SX-derived conditions.

These were verify's own closed forms before the conditions were derived from the law's CasADi SX
(`hgdctl.analysis.conditions`, `hgdctl.analysis.worstcase`): they read the model as numbers (A, g, Delta A,
Delta g, K, P) and the gains, never the law's expressions. Assumptions 1-3 and (34) are verify's own
(`assumptions`), since they do not involve the surface.
"""

from __future__ import annotations

import math

import numpy as np

from hgdctl.analysis.verify import CONDITION_IDS, Condition, Gains, Model, VerifyError, assumptions


def _poly_max(coeffs: list[float], R: float) -> tuple[float, float]:
    """Return (max, argmax) of the polynomial sum c_k r^k over [0, R], from its critical points."""
    p = np.polynomial.Polynomial(coeffs)
    cands = [0.0, R]
    if len(coeffs) > 2:
        cands += [float(c.real) for c in p.deriv().roots() if abs(float(c.imag)) < 1e-12 and 0.0 < float(c.real) < R]
    vals = [float(p(c)) for c in cands]
    i = int(np.argmax(vals))
    return vals[i], cands[i]


def _gamma_extremes(g: np.ndarray, dg: np.ndarray, k: Gains, R: float) -> tuple[float, float, float, float]:
    """(min, argmin ||x||, max, argmax ||x||) of Gamma (26) over ||x|| <= R: `gamma_closed` at explicit states.

    With Delta g = c g (|c| < 1), Gamma depends on x through r = ||x|| and t = x'g only and is monotone in |t| on
    each sign of t, so its extremes lie on x = +-r g / ||g|| or on x orthogonal to g, at r in {0, R,
    sqrt(sigma / zeta1)}: each candidate is a state vector evaluated by the pointwise formula.
    """
    G = float(np.linalg.norm(g))
    c = float(dg @ g) / G**2 if G > 0 else 0.0
    if not np.allclose(dg, c * g, rtol=1e-12, atol=1e-12 * max(G, 1.0)) or not -1.0 < c < 1.0:
        raise VerifyError(f"(31): closed form needs Delta g = c g with |c| < 1; here c = {c:.3g}")
    n = g.size
    along = g / G if G > 0 else np.eye(n)[0]
    ortho = np.linalg.svd(along[None, :])[2][-1] if n > 1 else along  # a unit vector with x'g = 0
    radii = [0.0, R] + ([math.sqrt(k.sigma / k.zeta1)] if k.zeta1 > 0 and math.sqrt(k.sigma / k.zeta1) < R else [])
    vals = [(gamma_closed(r * d, g, dg, k), r) for r in radii for d in (along, -along, ortho)]
    lo, hi = min(vals), max(vals)
    return lo[0], lo[1], hi[0], hi[1]


def b0_closed(x: np.ndarray, k: Gains) -> float:
    """sigma + zeta0 ||x|| + zeta1 ||x||^2: b(x) without its input-direction term, (19)."""
    r = float(np.linalg.norm(x))
    return k.sigma + k.zeta0 * r + k.zeta1 * r * r


def gamma_closed(x: np.ndarray, g: np.ndarray, dg: np.ndarray, k: Gains, P: np.ndarray | None = None) -> float:
    """Gamma of (26) with the weight P: (b - x'P g) / (b + x'P Delta g), b = b0 + |x'P g|."""
    gs = g if P is None else P @ g
    dgs = dg if P is None else P @ dg
    b = b0_closed(x, k) + abs(float(x @ gs))
    return (b - float(x @ gs)) / (b + float(x @ dgs))


def check(model: Model, gains: Gains, R: float, P: np.ndarray | None = None):
    """Return the bounds and every condition over ||x|| <= R, in closed form (verify's former `check`)."""
    pn = 1.0 if P is None else float(np.linalg.norm(P, 2))
    g_s = model.g if P is None else P @ model.g
    dg_s = model.dg if P is None else P @ model.dg
    b, out = assumptions(model, gains, R)
    k = gains
    xi0, xi1, beta0, beta1 = b.xi0.value, b.xi1.value, b.beta0.value, b.beta1.value
    # (33), (35): gain >= epsilon (sigma + zeta0 r + zeta1 r^2) / sigma; (36): eta1 >= (sigma delta)^-1 [...].
    quad = [k.sigma, k.zeta0, k.zeta1]
    for cid, name, eps, gain in (("33", "lambda0", k.epsilon1, k.lambda0), ("35", "eta0", k.epsilon2, k.eta0)):
        need, r_n = _poly_max([eps * c / k.sigma for c in quad], R)
        out.append(
            Condition(
                cid,
                gain >= need,
                gain - need,
                {"norm_x": r_n},
                {name: need},
                "exact: maximum of a polynomial in ||x|| over [0, R] at its critical points",
                f"{name} >= epsilon (zeta1 ||x||^2 + zeta0 ||x|| + sigma) / sigma: {name} = {gain:g}, "
                f"needs {need:.6g} at ||x|| = {r_n:.6g}",
                {name: gain, f"{name}_min": need},
            )
        )
    out.append(
        Condition(
            "34",
            k.lambda1 >= 0,
            k.lambda1,
            {"norm_x": 0.0},
            {"lambda1": 0.0},
            "exact",
            f"lambda1 >= 0: lambda1 = {k.lambda1:g}",
        )
    )
    bracket = np.polynomial.Polynomial(
        [xi0 + k.zeta0 * beta0, xi1 + k.zeta0 * beta1 + k.zeta1 * beta0, k.zeta1 * beta1]
    )
    rhs = np.polynomial.Polynomial([c / k.sigma for c in quad]) * bracket * pn
    need36, r36 = _poly_max(list(rhs.coef), R)
    out.append(
        Condition(
            "36",
            k.eta1 >= need36,
            k.eta1 - need36,
            {"norm_x": r36},
            {"eta1": need36},
            "exact: maximum of a polynomial in ||x|| over [0, R] at its critical points, with the bounds above",
            "eta1 >= (sigma delta)^-1 [xi0 + zeta0 beta0 + (xi1 + zeta0 beta1 + zeta1 beta0) ||x|| + zeta1 beta1 "
            "||x||^2]"
            + (f" ||P|| (||P|| = {pn:.6g})" if P is not None else "")
            + f": eta1 = {k.eta1:g}, needs {need36:.6g} at ||x|| = {r36:.6g}",
            {"eta1": k.eta1, "eta1_min": need36},
        )
    )

    # (31): 0 < Gamma <= 1 with Gamma = (b - x'g) / (b + x'Delta g), (26).
    gmin, rmin, gmax, rmax = _gamma_extremes(g_s, dg_s, k, R)
    m31 = min(gmin, 1.0 - gmax)
    at = rmax if 1.0 - gmax <= gmin else rmin
    xw = (-at * g_s / np.linalg.norm(g_s)).tolist() if 1.0 - gmax <= gmin else None
    out.append(
        Condition(
            "31",
            gmin > 0 and gmax <= 1.0,
            m31,
            {"norm_x": at, "x": xw},
            None,
            "exact: Gamma of (26) at its extremes over ||x|| <= R (Delta g = c g)",
            f"0 < Gamma <= 1: Gamma in [{gmin:.6g}, {gmax:.6g}]; Gamma <= 1 means x'(g + Delta g) >= 0, which no "
            "gain of b(x) can give where x'g < 0 (the paper's (28) holds only for x'g >= 0)",
            {"gamma_min": gmin, "gamma_max": gmax},
        )
    )
    out.sort(key=lambda c: CONDITION_IDS.index(c.id))
    for c in out:
        if not math.isfinite(c.margin):
            raise VerifyError(f"condition ({c.id}): non-finite margin {c.margin}; reduce the region or check the gains")
    return b, out
