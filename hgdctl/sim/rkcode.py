"""[5] C of the adaptive integrator: a tableau rendered into templates/*.c.in (`string.Template`).

The coefficients are written as round-trip double literals, the stages unrolled with zero
coefficients left out; every method of `tableaus.TABLEAUS` goes into one translation unit
with the model's CasADi-generated functions, so switching method never recompiles.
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


def render_method(tab: Tableau) -> str:
    """C of one method: dense output and the segment integrator (templates/rk_method.c.in)."""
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
    return Template((TEMPLATES / "rk_method.c.in").read_text()).substitute(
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
        stiff_limit=_lit(STIFF_FRACTION * tab.real_stability_limit),
    )


def render_source(
    functions: list[ca.Function], name: str, sizes: Mapping[str, int | str], driver: str, extra: str = ""
) -> str:
    """One translation unit: CasADi C of `functions`, sizes, the common part, `extra`, every method and its driver."""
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
        parts += [render_method(tab), Template(body).substitute(M=tab.name)]
    return "\n".join(parts)
