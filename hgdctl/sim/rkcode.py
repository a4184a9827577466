"""[5] C of the adaptive integrator: a tableau rendered into templates/*.c.in (`string.Template`).

The coefficients are written as round-trip double literals, the stages unrolled with zero
coefficients left out; every method of `tableaus.TABLEAUS` goes into one translation unit
with the model's CasADi-generated functions, so switching method never recompiles. A continuous loop's unit also
has the stiff methods ``auto`` and ``rosenbrock23`` (`render_stiff`): one more rendering of the explicit segment
template for tsit5 with the Rosenbrock23 step beside its stages; the explicit methods' C is unchanged by it (the
same text as without them, so their results are bit-identical).
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from string import Template

import casadi as ca
import numpy as np

from hgdctl.core.cbuild import generate
from hgdctl.sim.tableaus import TABLEAUS, Tableau

#: A step counts as stability-limited when its estimated h |lambda| exceeds this fraction of the
#: method's stability limit on the negative real axis.
STIFF_FRACTION = 0.9
#: Hairer's PI controller: beta = PI_BETA_K / k with k = error_order + 1 (0.04 for a 5(4) pair, as DOPRI5).
PI_BETA_K = 0.2

TEMPLATES = Path(__file__).parent / "templates"


def _lit(v: float) -> str:
    return repr(float(v))


def _combination(coeffs: np.ndarray, var: str = "K[{i}][n]") -> str:
    terms = [f"{_lit(a)} * {var.format(i=i)}" for i, a in enumerate(coeffs) if a != 0.0]
    return " + ".join(terms) if terms else "0.0"


#: Method "auto": the explicit pair of its non-stiff steps (its segment is rendered with the Rosenbrock step in).
AUTO_EXPLICIT = "tsit5"


def _snippet(name: str, **fields: object) -> str:
    """A template piece rendered, without its final newline (it is placed inside another template's line)."""
    return Template((TEMPLATES / name).read_text()).substitute(fields).rstrip("\n")


def _method_fields(tab: Tableau) -> dict[str, str | int]:
    """Substitutions of templates/rk_method.c.in for the explicit pair `tab`."""
    s = tab.stages
    stages = []
    for i in range(1, s):
        target = "y1" if i == s - 1 else ("ys" if i == s - 2 else "yt")
        stages.append(f"    for (int n = 0; n < NW; ++n) {target}[n] = y[n] + h * ({_combination(tab.a[i, :i])});")
        stages.append(f"    {'ad_f_end' if i == s - 1 else 'ad_f'}(c, {target}, q, K[{i}]);")
    weights = []
    for i in range(s):
        d = tab.dense[i]
        if np.any(d != 0.0):
            horner = _lit(d[-1])
            for v in d[-2::-1]:
                horner = f"{_lit(v)} + th * ({horner})"
            weights.append(f"  bw[{i}] = th * ({horner});")
        else:
            weights.append(f"  bw[{i}] = 0.0;")
    k = tab.error_order + 1
    beta = PI_BETA_K / k
    used = [i for i in range(s) if np.any(tab.dense[i] != 0.0)]
    lim = _lit(STIFF_FRACTION * tab.real_stability_limit)
    return dict(
        M=tab.name,
        title=tab.title,
        S=s,
        stages="\n".join(stages),
        error_terms=_combination(tab.e),
        dense_weights="\n".join(weights),
        dense_terms=" + ".join(f"bw[{i}] * K[{i}][n]" for i in used),
        expo1=_lit(1.0 / k - 0.75 * beta),
        beta=_lit(beta),
        hinit_order=k,
        stiffness=_snippet("rk_stiffness.c.in", S=s, lim=lim),
        locals="",
        fend=f"K[{s} - 1]",
        fsal=f"prev.K[{s} - 1]",
    )


def render_method(tab: Tableau) -> str:
    """C of one method: dense output and the segment integrator (templates/rk_method.c.in)."""
    return Template((TEMPLATES / "rk_method.c.in").read_text()).substitute(_method_fields(tab))


def ros_rows(tab: Tableau) -> tuple[np.ndarray, np.ndarray]:
    """CA, CB with sum_i P_i(th) CA_i = th and sum_i P_i(th) CB_i = th^2 for the dense weights P_i of `tab`.

    The least-norm solution over all stage rows: a Rosenbrock step's continuous extension y + h (th A + th^2 B)
    is then `tab`'s dense output of the rows K_i = CA_i A + CB_i B.
    """
    target = np.zeros((tab.dense.shape[1], 2))
    target[0, 0] = target[1, 1] = 1.0
    x, *_ = np.linalg.lstsq(tab.dense.T, target, rcond=None)
    if not np.allclose(tab.dense.T @ x, target, rtol=0.0, atol=1e-13):
        raise ValueError(f"{tab.name}: its dense output cannot represent a quadratic")
    return x[:, 0], x[:, 1]


def _c_array(v: np.ndarray) -> str:
    return "{" + ", ".join(_lit(a) for a in v) + "}"


def render_stiff(tab: Tableau) -> str:
    """C of the Rosenbrock step (templates/rk_rosenbrock.c.in) and the combined segment ``auto_segment``.

    The segment is templates/rk_method.c.in rendered for the explicit pair `tab` with a Rosenbrock23 step
    beside its stages (``c->ros`` chooses per step): one copy of the log, peaks, events and statuses.
    """
    f = _method_fields(tab)
    s = tab.stages
    ca_, cb_ = ros_rows(tab)
    ros = Template((TEMPLATES / "rk_rosenbrock.c.in").read_text()).substitute(
        S=s, EXPLICIT=tab.name, ros_ca=_c_array(ca_), ros_cb=_c_array(cb_)
    )
    lim = _lit(STIFF_FRACTION * tab.real_stability_limit)
    explicit = "\n".join("  " + line for line in str(f["stages"]).split("\n"))
    f |= dict(
        M="auto",
        title=f"{tab.title} switching to Rosenbrock23 when stiff",
        stages=_snippet("rk_auto_stages.c.in", S=s, expo1=f["expo1"], beta=f["beta"], explicit=explicit),
        error_terms=f"was_ros ? er[n] : ({f['error_terms']})",
        expo1="ex1",
        beta="bet",
        hinit_order="(c->ros ? 3 : " + str(f["hinit_order"]) + ")",
        stiffness=_snippet("rk_auto_accept.c.in", S=s, lim=lim),
        locals="\n  double rk1[NW], rk2[NW], er[NW], fe[NW], J[NW * NW]; /* the Rosenbrock step's */\n"
        "  int jac_ok = 0, was_ros = 0;",
        fend="(was_ros ? fe : K[" + str(s) + " - 1])",
        fsal="(was_ros ? fe : prev.K[" + str(s) + " - 1])",
    )
    return ros + "\n" + Template((TEMPLATES / "rk_method.c.in").read_text()).substitute(f)


def render_source(
    functions: list[ca.Function],
    name: str,
    sizes: Mapping[str, int | str],
    driver: str,
    extra: str = "",
    stiff: bool = False,
) -> str:
    """One translation unit: CasADi C of `functions`, sizes, the common part, `extra`, every method and its driver.

    With `stiff` (a continuous loop whose `functions` include ``ad_jac``, and ``ad_jac_m`` with switching
    functions) also the methods ``auto`` and ``rosenbrock23``: both run the combined segment (`render_stiff`),
    ``rosenbrock23`` with the Rosenbrock step only.
    """
    sizes = {
        "SZ_ARG": max(f.sz_arg() for f in functions),
        "SZ_RES": max(f.sz_res() for f in functions),
        "SZ_IW": max(f.sz_iw() for f in functions),
        "SZ_W": max(f.sz_w() for f in functions),
        **sizes,
    }
    parts = [generate(functions, name), "".join(f"#define {k} {v}\n" for k, v in sizes.items())]
    parts += [(TEMPLATES / "rk_common.c.in").read_text(), extra]
    body = (TEMPLATES / driver).read_text()
    for tab in TABLEAUS.values():
        parts += [render_method(tab), Template(body).substitute(M=tab.name, SEG=tab.name, init="")]
    if stiff:
        parts.append(render_stiff(TABLEAUS[AUTO_EXPLICIT]))
        parts.append(Template(body).substitute(M="auto", SEG="auto", init="\n  c.ros_auto = 1;"))
        parts.append(Template(body).substitute(M="rosenbrock23", SEG="auto", init="\n  c.ros = 1;"))
    return "\n".join(parts)
