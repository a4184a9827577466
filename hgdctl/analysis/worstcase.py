"""Certified worst cases of a CasADi SX expression f(x) over the ball ||x|| <= R.

`maximize` returns a bracket [lo, hi] of sup f over the ball:

- **reduction** (`reduce`): the SX algorithm of f is replayed; every polynomial part of degree
  <= 2 in x that feeds a non-polynomial operation is classified by its exact Taylor data
  (value, gradient, Hessian at 0, from CasADi): c + mu x'x (radial) becomes c + mu rho^2,
  c + v'x (linear) becomes c + t_v. So f(x) = F(rho, t_1, ..., t_k) holds exactly; linear
  forms parallel to an earlier one (within `PARALLEL_RTOL`, the rounding of P B) share its t,
  and a t on which F does not depend (its derivative is symbolically zero) is dropped. Anything
  else (a general quadratic form under a square root, a cubic term) is refused: no bound is
  made up.
- **upper end**: interval branch and bound of F over rho in [0, R], t_j = ||v_j|| rho tau_j,
  tau_j in [-1, 1], in outward-rounded interval arithmetic on F's own SX algorithm. With one t
  the domain is exactly the image of the ball; with several it is a box relaxation (sound, maybe
  loose).
- **lower end**: f itself (the unreduced SX) at feasible points: the reduced maximiser mapped
  back to x, and CasADi's ``nlpsol`` (ipopt) started from it. The lower end is a value of f in
  the region, the upper end a proof: the verdicts use the conservative end.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from hgdctl.core.errors import HgdctlError

#: Branch and bound stops when hi - lo <= BRACKET_RTOL * max(|lo|, BRACKET_ATOL).
BRACKET_RTOL = 1e-13
BRACKET_ATOL = 1e-300
#: Branch and bound budget: iterations and live boxes (the bracket is still sound when it stops early).
MAX_ITER = 400
MAX_BOXES = 8192
#: The initial boxes split rho geometrically down to R 2^-SLABS.
SLABS = 60
#: Two linear forms v, w with ||w - alpha v|| <= PARALLEL_RTOL ||w|| share one variable t (alpha snapped to 1
#: within the same tolerance): they differ by the rounding of products such as P B.
PARALLEL_RTOL = 1e-12


class Unreducible(HgdctlError):
    """The expression is not a function of ||x|| and linear forms of x (no certified bound is made)."""


@dataclass(frozen=True)
class Reduced:
    """f(x) = F(rho, t) with rho = ||x|| and t_j = v_j'x."""

    G: ca.Function
    """F on the reduced domain: G([rho; tau]) = F(rho, ||v_j|| rho tau_j)."""
    grad: ca.Function | None
    """The gradient of G (for the mean-value enclosure), None where an operation has no interval rule."""
    directions: np.ndarray
    """The v_j (k x n)."""


@dataclass(frozen=True)
class Bracket:
    """sup f over the region lies in [lo, hi]; lo = f(x_lo) at a point of the region."""

    lo: float
    hi: float
    x_lo: np.ndarray
    """A point of the region where f = lo."""
    method: str


# -- reduction -------------------------------------------------------------------------------------
_UNARY = (ca.OP_NEG, ca.OP_SQ, ca.OP_TWICE, ca.OP_SQRT, ca.OP_FABS, ca.OP_TANH, ca.OP_INV, ca.OP_EXP, ca.OP_SIGN)
_BINARY = (ca.OP_ADD, ca.OP_SUB, ca.OP_MUL, ca.OP_DIV, ca.OP_FMIN, ca.OP_FMAX)


@dataclass
class _Poly:
    expr: ca.SX
    degree: int


def reduce(f: ca.SX, x: ca.SX) -> Reduced:
    """Rewrite the scalar f(x) as F(||x||, v_1'x, ..., v_k'x), exactly (see the module docstring)."""
    fun = ca.Function("f", [x], [f])
    n = x.numel()
    rho = ca.SX.sym("rho")
    dirs: list[np.ndarray] = []
    tsyms: list[ca.SX] = []

    def linear(v: np.ndarray) -> ca.SX:
        nv = float(np.linalg.norm(v))
        for d, t in zip(dirs, tsyms, strict=True):
            alpha = float(v @ d) / float(d @ d)
            if np.linalg.norm(v - alpha * d) <= PARALLEL_RTOL * nv:
                return t if abs(alpha - 1.0) <= PARALLEL_RTOL else alpha * t
        dirs.append(v)
        tsyms.append(ca.SX.sym(f"t{len(tsyms)}"))
        return tsyms[-1]

    def conv(w: Any) -> ca.SX:
        if not isinstance(w, _Poly):
            return w
        q = w.expr
        taylor = ca.Function("q", [x], [q, ca.gradient(q, x), ca.hessian(q, x)[0]])
        c_a, v_a, H = (np.array(a, dtype=float) for a in taylor(np.zeros(n)))
        c, v, M = float(c_a.ravel()[0]), v_a.ravel(), 0.5 * H
        if not np.any(M):
            return c + linear(v) if np.any(v) else ca.SX(c)
        mu = M[0, 0]
        if not np.any(v) and np.array_equal(M, mu * np.eye(n)):
            return c + mu * rho**2
        raise Unreducible(f"a quadratic form x'Mx + v'x with M not a multiple of I (M = {M.tolist()}) under {q}")

    work: dict[int, Any] = {}
    out = None
    for k in range(fun.n_instructions()):
        op, ins, outs = fun.instruction_id(k), fun.instruction_input(k), fun.instruction_output(k)
        if op == ca.OP_INPUT:
            work[outs[0]] = _Poly(x[ins[1]], 1)
        elif op == ca.OP_CONST:
            work[outs[0]] = _Poly(ca.SX(fun.instruction_constant(k)), 0)
        elif op == ca.OP_OUTPUT:
            out = conv(work[ins[0]])
        elif op in _UNARY:
            a = work[ins[0]]
            if isinstance(a, _Poly) and op in (ca.OP_NEG, ca.OP_TWICE):
                work[outs[0]] = _Poly(ca.SX.unary(op, a.expr), a.degree)
            elif isinstance(a, _Poly) and op == ca.OP_SQ and 2 * a.degree <= 2:
                work[outs[0]] = _Poly(ca.SX.unary(op, a.expr), 2 * a.degree)
            else:
                work[outs[0]] = ca.SX.unary(op, conv(a))
        elif op in _BINARY:
            a, b = work[ins[0]], work[ins[1]]
            if isinstance(a, _Poly) and isinstance(b, _Poly):
                deg = {
                    ca.OP_ADD: max(a.degree, b.degree),
                    ca.OP_SUB: max(a.degree, b.degree),
                    ca.OP_MUL: a.degree + b.degree,
                    ca.OP_DIV: a.degree if b.degree == 0 else 3,
                }.get(op, 3)
                if deg <= 2:
                    work[outs[0]] = _Poly(ca.SX.binary(op, a.expr, b.expr), deg)
                    continue
            work[outs[0]] = ca.SX.binary(op, conv(a), conv(b))
        else:
            raise Unreducible(f"operation {op} is not supported by the reduction")
    assert out is not None
    expr = ca.SX(out)
    keep = []
    for j, t in enumerate(tsyms):  # drop the t that F does not depend on (derivative symbolically zero)
        if ca.depends_on(expr, t) and not ca.jacobian(expr, t).is_zero():
            keep.append(j)
        else:
            expr = ca.substitute(expr, t, ca.SX(0))
    directions = np.array([dirs[j] for j in keep]).reshape(len(keep), n)
    # On the reduced domain: rho in [0, R], t_j = ||v_j|| rho tau_j with tau_j in [-1, 1].
    tau = ca.SX.sym("tau", len(keep))
    g = ca.substitute(
        expr,
        ca.vertcat(*[tsyms[j] for j in keep]) if keep else ca.SX(0, 1),
        ca.vertcat(*[float(np.linalg.norm(directions[i])) * rho * tau[i] for i in range(len(keep))])
        if keep
        else ca.SX(0, 1),
    )
    z = ca.vertcat(rho, tau)
    G = ca.Function("G", [z], [g])
    grad: ca.Function | None = None
    # The gradient encloses G's slopes (mean-value form, monotonicity) only where G is continuous: not with sign.
    if all(G.instruction_id(i) != ca.OP_SIGN for i in range(G.n_instructions())):
        try:
            grad = ca.Function("dG", [z], [ca.gradient(g, z)])
            interval(grad, [(np.zeros(1), np.zeros(1))] * z.numel())  # supported by the interval rules?
        except Unreducible:
            grad = None
    return Reduced(G, grad, directions)


# -- interval arithmetic on an SX algorithm ---------------------------------------------------------
def _down(a: np.ndarray) -> np.ndarray:
    return np.nextafter(a, -np.inf)


def _up(a: np.ndarray) -> np.ndarray:
    return np.nextafter(a, np.inf)


def _mul(alo: np.ndarray, ahi: np.ndarray, blo: np.ndarray, bhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    with np.errstate(invalid="ignore"):
        p = np.stack([alo * blo, alo * bhi, ahi * blo, ahi * bhi])
    p = np.where(np.isnan(p), 0.0, p)  # 0 * inf: the product of the finite end points is 0
    return p.min(axis=0), p.max(axis=0)


def _unary(op: int, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    if op == ca.OP_NEG:
        return -hi, -lo
    if op == ca.OP_TWICE:
        return 2 * lo, 2 * hi
    if op in (ca.OP_SQ, ca.OP_FABS):
        alo, ahi = np.abs(lo), np.abs(hi)
        mn = np.where((lo <= 0) & (hi >= 0), 0.0, np.minimum(alo, ahi))
        mx = np.maximum(alo, ahi)
        return (mn * mn, mx * mx) if op == ca.OP_SQ else (mn, mx)
    if op == ca.OP_SQRT:
        if np.any(hi < 0):
            raise Unreducible("square root of a negative interval")
        return np.sqrt(np.maximum(lo, 0.0)), np.sqrt(hi)
    if op == ca.OP_INV:
        return _divide(np.ones_like(lo), np.ones_like(hi), lo, hi)
    fn = {ca.OP_TANH: np.tanh, ca.OP_EXP: np.exp, ca.OP_SIGN: np.sign}[op]  # monotone
    return fn(lo), fn(hi)


def _divide(alo: np.ndarray, ahi: np.ndarray, blo: np.ndarray, bhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    zero = (blo <= 0) & (bhi >= 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        lo, hi = _mul(alo, ahi, 1.0 / np.where(zero, 1.0, bhi), 1.0 / np.where(zero, 1.0, blo))
    # 1/b is rounded too: widen by one more step below
    return np.where(zero, -np.inf, _down(lo)), np.where(zero, np.inf, _up(hi))


def interval(F: ca.Function, boxes: list[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, np.ndarray]:
    """Enclosure of F's first output over boxes of its inputs (one (lo, hi) pair of arrays per input nonzero).

    Returns (lo, hi), each (nnz of the output, number of boxes); structural zeros are [0, 0].
    """
    starts = np.cumsum([0] + [F.nnz_in(i) for i in range(F.n_in())])
    work: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    size = boxes[0][0].shape
    res_lo, res_hi = np.zeros((F.nnz_out(0), *size)), np.zeros((F.nnz_out(0), *size))
    for k in range(F.n_instructions()):
        op, ins, outs = F.instruction_id(k), F.instruction_input(k), F.instruction_output(k)
        if op == ca.OP_INPUT:
            j = int(starts[ins[0]] + ins[1])
            work[outs[0]] = boxes[j]
            continue
        if op == ca.OP_CONST:
            c = np.full(size, float(F.instruction_constant(k)))
            work[outs[0]] = (c, c)
            continue
        if op == ca.OP_OUTPUT:
            if outs[0] == 0:
                res_lo[outs[1]], res_hi[outs[1]] = work[ins[0]]
            continue
        if op in _UNARY:
            lo, hi = _unary(op, *work[ins[0]])
        elif op in _BINARY:
            (alo, ahi), (blo, bhi) = work[ins[0]], work[ins[1]]
            if op == ca.OP_ADD:
                lo, hi = alo + blo, ahi + bhi
            elif op == ca.OP_SUB:
                lo, hi = alo - bhi, ahi - blo
            elif op == ca.OP_MUL:
                lo, hi = _mul(alo, ahi, blo, bhi)
            elif op == ca.OP_DIV:
                lo, hi = _divide(alo, ahi, blo, bhi)
            elif op == ca.OP_FMIN:
                lo, hi = np.minimum(alo, blo), np.minimum(ahi, bhi)
            else:
                lo, hi = np.maximum(alo, blo), np.maximum(ahi, bhi)
        else:
            raise Unreducible(f"operation {op} has no interval rule")
        work[outs[0]] = (_down(lo), _up(hi))
    return res_lo, res_hi


# -- branch and bound and the lower end ------------------------------------------------------------
def _enclose(red: Reduced, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Upper ends of G over boxes (rows): the natural enclosure, tightened by the mean-value form."""
    nat = interval(red.G, [(lo[:, i], hi[:, i]) for i in range(lo.shape[1])])[1][0]
    if red.grad is None:
        return nat
    c = 0.5 * (lo + hi)
    gc = interval(red.G, [(c[:, i], c[:, i]) for i in range(lo.shape[1])])[1][0]
    dlo, dhi = interval(red.grad, [(lo[:, i], hi[:, i]) for i in range(lo.shape[1])])
    mv = gc.copy()
    for i in range(lo.shape[1]):
        mv = _up(mv + _mul(dlo[i], dhi[i], _down(lo[:, i] - c[:, i]), _up(hi[:, i] - c[:, i]))[1])
    return np.fmin(nat, np.where(np.isnan(mv), np.inf, mv))


def _monotone(red: Reduced, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each box shrunk to its face where G is largest in every variable whose slope has one sign over the box.

    G is continuous and piecewise smooth (its gradient exists where no |.| or min/max switches, and the
    gradient's enclosure holds the one-sided slopes there), so a slope enclosure >= 0 over a box puts the
    box's maximum on its upper face in that variable, <= 0 on its lower face: the monotonicity test of
    interval branch and bound. On the collapsed faces the enclosures are tight (a point: rounding only).
    """
    if red.grad is None:
        return lo, hi
    dlo, dhi = interval(red.grad, [(lo[:, i], hi[:, i]) for i in range(lo.shape[1])])
    up = dlo.T >= 0  # nan compares False: no conclusion
    down = (dhi.T <= 0) & ~up
    return np.where(up, hi, lo), np.where(down, lo, hi)


def _split_dims(red: Reduced, lo: np.ndarray, hi: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """The dimension to bisect in each box: largest |dG/dz_i| times width where finite, else relative width."""
    rel = (hi - lo) / scale
    if red.grad is None:
        return np.argmax(rel, axis=1)
    dlo, dhi = interval(red.grad, [(lo[:, i], hi[:, i]) for i in range(lo.shape[1])])
    smear = np.maximum(np.abs(dlo), np.abs(dhi)).T * (hi - lo)
    ok = np.all(np.isfinite(smear), axis=1) & np.any(smear > 0, axis=1)
    return np.where(ok, np.argmax(np.where(np.isfinite(smear), smear, 0.0), axis=1), np.argmax(rel, axis=1))


def to_state(red: Reduced, point: np.ndarray, n: int, along: np.ndarray | None = None) -> np.ndarray:
    """A state x with ||x|| = rho and v_1'x = ||v_1|| rho tau_1 (exact only for k <= 1)."""
    rho = float(point[0])
    if len(red.directions) == 0:
        e = np.eye(n)[0] if along is None else along / np.linalg.norm(along)
        return rho * e
    v = red.directions[0] / np.linalg.norm(red.directions[0])
    tau = float(np.clip(point[1], -1.0, 1.0))
    w = np.linalg.svd(v[None, :])[2][1] if n > 1 else np.zeros(n)  # a unit vector orthogonal to v
    return rho * (tau * v + math.sqrt(max(0.0, 1.0 - tau * tau)) * w)


def _branch_and_bound(red: Reduced, R: float, below: float | None = None) -> tuple[float, float, np.ndarray, int]:
    """(lo, hi, argmax point, iterations) of G over the reduced domain; lo is G at a reduced point.

    With ``below``, boxes whose upper end is <= below are closed too: hi <= below proves sup G <= below.
    """
    k = len(red.directions)
    # rho in geometric slabs [0, R 2^-SLABS], ..., [R/2, R]: near rho = 0 every t is small in absolute terms
    edges = np.concatenate([[0.0], R * 2.0 ** -np.arange(SLABS, -1, -1)])
    # ... and every tau at 0, where |t| has its kink: on each side the enclosures are smooth
    signs = np.array(np.meshgrid(*[[-1.0, 0.0]] * k, indexing="ij")).reshape(k, -1).T if k else np.zeros((1, 0))
    lo = np.array([[e, *sg] for e in edges[:-1] for sg in signs])
    hi = np.array([[e, *(sg + 1.0)] for e in edges[1:] for sg in signs])
    scale = np.array([R] + [2.0] * k)
    best, best_pt, bound = -math.inf, lo[0].copy(), -math.inf
    corners = np.array(np.meshgrid(*[[0.0, 1.0]] * (k + 1), indexing="ij")).reshape(k + 1, -1).T
    it = 0
    for it in range(1, MAX_ITER + 1):
        lo, hi = _monotone(red, lo, hi)
        fhi = _enclose(red, lo, hi)
        pts = np.concatenate([0.5 * (lo + hi)] + [lo + c * (hi - lo) for c in corners])
        vals = np.array(red.G.map(pts.shape[0])(pts.T)).ravel()
        vals = np.where(np.isnan(vals), -math.inf, vals)
        top = np.flatnonzero(vals == vals.max())
        i = int(top[np.argmin(pts[top, 0])])  # ties: the smallest ||x||
        if vals[i] > best or (vals[i] == best and pts[i, 0] < best_pt[0]):
            best, best_pt = float(vals[i]), pts[i].copy()
        tol = BRACKET_RTOL * max(abs(best), BRACKET_ATOL)
        live = fhi > best + tol
        if below is not None:
            live &= fhi > below
        if np.any(~live):
            bound = max(bound, float(fhi[~live].max()))
        if not np.any(live):
            break
        if it == MAX_ITER or np.count_nonzero(live) > MAX_BOXES:  # out of budget: the bracket stays wider
            bound = max(bound, float(fhi[live].max()))
            break
        lo, hi = lo[live], hi[live]
        rows = np.arange(lo.shape[0])
        dim = _split_dims(red, lo, hi, scale)
        mid = 0.5 * (lo + hi)[rows, dim]
        lo2, hi1 = lo.copy(), hi.copy()
        hi1[rows, dim] = mid
        lo2[rows, dim] = mid
        lo, hi = np.concatenate([lo, lo2]), np.concatenate([hi1, hi])
    return best, max(bound, best), best_pt, it


def _nlp_point(f: ca.SX, x: ca.SX, R: float, x_start: np.ndarray) -> np.ndarray | None:
    """ipopt's maximiser of f over ||x||^2 <= R^2 from x_start, pulled into the ball (None if it fails)."""
    solver = ca.nlpsol(
        "worst", "ipopt", {"x": x, "f": -f, "g": ca.dot(x, x)},
        {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes", "ipopt.max_iter": 100, "error_on_fail": False},
    )  # fmt: skip
    sol = solver(x0=x_start, lbg=-math.inf, ubg=R * R)
    xs = np.array(sol["x"], dtype=float).ravel()
    if not np.all(np.isfinite(xs)):
        return None
    nx = float(np.linalg.norm(xs))
    return xs * (R / nx) * (1 - 1e-15) if nx > R else xs


def converged(lo: float, hi: float) -> bool:
    """Whether a bracket is as tight as the branch and bound aims for."""
    return hi - lo <= 2 * BRACKET_RTOL * max(abs(lo), BRACKET_ATOL)


def maximize(f: ca.SX, x: ca.SX, R: float, along: np.ndarray | None = None, nlp: bool | None = None) -> Bracket:
    """Certified bracket of sup f(x) over ||x|| <= R (module docstring); ``along`` is the direction of the
    reported point when f depends on ||x|| only. ``nlp``: run ipopt for the lower end (default: only when the
    branch and bound did not close the bracket)."""
    red = reduce(f, x)
    n = x.numel()
    red_lo, hi, pt, iters = _branch_and_bound(red, R)
    fx = ca.Function("f", [x], [f])
    cands = [to_state(red, pt, n, along)]
    if nlp or (nlp is None and not converged(float(fx(cands[0])), hi)):
        got = _nlp_point(f, x, R, cands[0])
        if got is not None:
            cands.append(got)
    vals = [float(fx(c)) for c in cands]
    i = int(np.argmax(vals))
    lo, x_lo = vals[i], cands[i]
    k = len(red.directions)
    how = (
        f"the SX reduced to F(||x||{''.join(f', t{j}' for j in range(k))}), interval branch and bound "
        f"({iters} rounds{', box relaxation of the t' if k > 1 else ''}); lower "
        f"end f(x) at a point of the region ({'ipopt (nlpsol)' if i == 1 else 'the reduced maximiser'})"
    )
    if hi < lo:  # rounding of f between its own two evaluations: the bracket holds both
        hi = lo
    return Bracket(lo, hi, x_lo, how)


def minimize(f: ca.SX, x: ca.SX, R: float, nlp: bool | None = None) -> Bracket:
    """Certified bracket of inf f over ||x|| <= R, as [lo, hi] of the infimum (x at hi: a point where f = hi)."""
    b = maximize(-f, x, R, nlp=nlp)
    return Bracket(-b.hi, -b.lo, b.x_lo, b.method)


#: Relative gaps tried, in order, for the upper end of a ratio's bracket (`maximize_ratio`).
RATIO_GAPS = (BRACKET_RTOL, 1e-12, 1e-11, 1e-10, 3e-10, 1e-9)


def maximize_ratio(num: ca.SX, den: ca.SX, x: ca.SX, R: float) -> Bracket:
    """Certified bracket of sup num/den over ||x|| <= R, for den > 0 there (a level-set test).

    Interval arithmetic on a quotient whose numerator and denominator share a large |v'x| loses the
    cancellation (the enclosure of (1 + |t| - t) / (1 + |t|) over t in [0, T] reaches 1 + T). So the
    upper end is proved as a level instead: den > 0 (certified minimum), and for gamma slightly above
    the lower end, sup (num - gamma den) <= 0 by the branch and bound, whose operand has no quotient
    and whose slopes have one sign on each side of t = 0. The lower end is num/den at a point of the
    region (the reduced maximiser of the quotient, or ipopt). Gaps `RATIO_GAPS` are tried in turn; if none
    is proved, the quotient's own branch and bound (`maximize`) is the answer.
    """
    f = num / den
    dmin = minimize(den, x, R)
    base = maximize(f, x, R, nlp=True)
    if not dmin.lo > 0:
        return base
    lo = base.lo
    for gap in RATIO_GAPS:
        gamma = lo + gap * max(abs(lo), BRACKET_ATOL)
        red = reduce(num - gamma * den, x)
        _, hi, _, iters = _branch_and_bound(red, R, below=0.0)
        if hi <= 0.0:
            how = (
                f"level set: den >= {dmin.lo:.6g} > 0 certified, sup (num - gamma den) <= 0 at gamma = lo (1 + "
                f"{gap:g}) by interval branch and bound ({iters} rounds) on its reduction; lower end f(x) at a point"
            )
            return Bracket(lo, max(gamma, base.lo), base.x_lo, how)
    return base


def minimize_ratio(num: ca.SX, den: ca.SX, x: ca.SX, R: float) -> Bracket:
    """Certified bracket of inf num/den over ||x|| <= R (den > 0), as [lo, hi] of the infimum (x at hi)."""
    b = maximize_ratio(-num, den, x, R)
    return Bracket(-b.hi, -b.lo, b.x_lo, b.method)
