"""Interactive design of u0 variants, side-by-side comparison, and the design report.

An `Explorer` holds one compiled closed loop and re-simulates it for a variant of the
nominal law u0 (poles, LQR weights Q and R, or the mu-law row C and rate k) and of the
numeric sliding-mode gains, without recompiling: the gain K and every gain of the
sliding layer are runtime parameters of the compiled loop
(`hgdctl.simulate.ClosedLoop.parameters_with`). Each evaluation returns an
`Exploration` (the variant as a validated `Design`, its `NominalDesign`, the nominal
closed-loop eigenvalues, the `SimResult` and the `Metrics`).

On top of it:

- `Comparison` collects variants or designs side by side (a metrics table, overlaid
  e, u, s and a pole map) and backs ``hgdctl compare``;
- `report_html` writes the self-contained design review page of ``hgdctl report``;
- `U0Panel` and `LayerPanel` are the ipywidgets front ends of the notebooks (their
  callbacks are plain methods, testable without a browser).
"""

from __future__ import annotations

import argparse
import base64
import dataclasses
import datetime
import html
import importlib
import importlib.util
import json
import math
import os
import tempfile
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from . import plotting
from .design import Design, load_design, to_toml
from .errors import HgdctlError
from .metrics import KEYS, LABELS, UNITS, Metrics, conventions, format_table, metrics
from .nominal import NominalDesign, design_nominal, mu_gain
from .output import atomic_write
from .simulate import ClosedLoop, SimResult, closed_loop

#: Controller keys compiled into the loop's structure (a change builds another loop, once).
STRUCTURAL = ("kind", "switching", "integration")
#: Controller keys that are runtime parameters of the compiled loop (same names in the ParamSet).
RUNTIME_GAINS = (
    "sigma",
    "zeta0",
    "zeta1",
    "lambda0",
    "lambda1",
    "eta0",
    "eta1",
    "epsilon",
    "smc_k",
    "smc_eta",
    "ismc_rho",
)
#: Environment variable read by the notebooks: simulated horizon (s), to run them quickly in tests.
HORIZON_ENV = "HGDCTL_NOTEBOOK_HORIZON"
#: Controller period used by the report's export section when the design is continuous-time (s).
DEFAULT_EXPORT_TS = 1e-5


# -- variants of u0 ---------------------------------------------------------------------
def place_variant(poles: Iterable[complex]) -> dict[str, Any]:
    """Return the nominal overrides of a pole-placement u0 with these closed-loop poles (1/s)."""
    p = np.asarray(list(poles), dtype=complex)
    return {"method": "place", "poles": p.real.tolist(), "poles_im": p.imag.tolist()}


def lqr_variant(Q: Iterable[float], R: float) -> dict[str, Any]:
    """Return the nominal overrides of an LQR u0 with state weights diag(Q) and input weight R."""
    return {"method": "lqr", "Q": [float(q) for q in Q], "R": float(R)}


def mu_variant(k: float, C: Iterable[float] | None = None) -> dict[str, Any]:
    """Return the nominal overrides of the paper's mu = C x law with rate k (1/s) and, optionally, row C."""
    out: dict[str, Any] = {"method": "mu", "k": float(k)}
    if C is not None:
        out["C"] = [float(c) for c in C]
    return out


def _plain(value: Any) -> Any:
    """Numpy scalars and arrays as the plain Python values that design overrides take."""
    if isinstance(value, np.ndarray | list | tuple):
        return [_plain(v) for v in np.asarray(value).tolist()]
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def linear_gain(design: Design, nominal: NominalDesign, A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Return the gain of the law's linear part: K of u0, or (CB)^-1 (CA + k C) for SMC."""
    if design.controller.kind == "smc":
        return mu_gain(A, B, np.array(design.nominal.C), design.controller.smc_k, design.source)
    return nominal.K


def _sorted(p: np.ndarray) -> np.ndarray:
    return p[np.lexsort((p.imag, p.real))]


# -- one evaluation ---------------------------------------------------------------------
@dataclass(frozen=True)
class Exploration:
    """One evaluated variant: the design it is, what u0 does, and the closed-loop run."""

    label: str
    """Row name in tables and legends."""
    design: Design
    """The variant as a validated design (``to_toml(design)`` reproduces it)."""
    nominal: NominalDesign
    """u0 = -K x on the nominal (A, B): K, poles, damping."""
    eigenvalues: np.ndarray
    """Eigenvalues of the nominal linear closed loop A - B K_lin, sorted (1/s); K_lin is K of u0,
    or the linear part (CB)^-1 (CA + k C) of the SMC law."""
    result: SimResult
    """The simulated run on the design's (nonlinear) plant."""
    metrics: Metrics
    """Regulation metrics of the run."""
    elapsed: float
    """Wall time of the evaluation: design check, gain, simulation and metrics (s)."""

    @property
    def time(self) -> np.ndarray:
        """Log instants (s)."""
        return self.result.time

    @property
    def e(self) -> np.ndarray:
        """Transmission error (rad)."""
        return self.result.e

    @property
    def u(self) -> np.ndarray:
        """Control voltage (V)."""
        return self.result.u

    @property
    def s(self) -> np.ndarray:
        """Sliding variable."""
        return self.result.s


class Explorer:
    """Re-simulate a base design for u0 variants and sliding-layer gains without recompiling.

    Parameters
    ----------
    design : Design
        The base design: plant, simulation scenario and the loop's structure.
    warn : bool
        Let `hgdctl.simulate.CoarseStepWarning` through when a variant's fast poles make the
        RK4 step too coarse.
    dt : float, optional
        RK4 step of every variant (s). Default: the base design's ``simulation.dt`` or, when
        that is 0, the automatic step of the base design, found once; each variant's run is
        still checked against it (``warn``).

    Notes
    -----
    The nominal variant and the keys in `RUNTIME_GAINS` only change the parameter vector of
    the compiled loop. A change of `STRUCTURAL` keys (kind, switching, integration) uses the
    closed loop of that structure, built and compiled once, then cached.
    """

    def __init__(self, design: Design, warn: bool = True, dt: float | None = None) -> None:
        self.base = design
        self.warn = warn
        self.loop: ClosedLoop = closed_loop(design)
        self._dt = dt or design.simulation.dt or None

    @property
    def dt(self) -> float:
        """The RK4 step of the variants (s), found from the base design on first use."""
        if self._dt is None:
            self._dt = self.loop.run(warn=False).dt
        return self._dt

    def variant(self, nominal: Mapping[str, Any] | None = None, controller: Mapping[str, Any] | None = None) -> Design:
        """Return the base design with nominal and controller overrides applied and validated."""
        over = {f"nominal.{k}": _plain(v) for k, v in (nominal or {}).items()}
        over.update({f"controller.{k}": _plain(v) for k, v in (controller or {}).items()})
        if "nominal.poles" in over and "nominal.poles_im" not in over:
            over["nominal.poles_im"] = []
        return self.base.replace(over) if over else self.base

    def _loop_for(self, design: Design) -> ClosedLoop:
        structure = {f"controller.{k}": getattr(design.controller, k) for k in STRUCTURAL}
        if all(getattr(self.base.controller, k) == getattr(design.controller, k) for k in STRUCTURAL):
            return self.loop
        return closed_loop(self.base.replace(structure))

    def evaluate(
        self,
        nominal: Mapping[str, Any] | None = None,
        controller: Mapping[str, Any] | None = None,
        label: str | None = None,
    ) -> Exploration:
        """Evaluate one variant of the base design.

        Parameters
        ----------
        nominal : mapping, optional
            `NominalSpec` overrides, e.g. ``place_variant([...])``, ``lqr_variant(Q, R)``,
            ``mu_variant(k)`` or ``{"k": 8.0}``.
        controller : mapping, optional
            `ControllerSpec` overrides: the gains in `RUNTIME_GAINS` and the keys in `STRUCTURAL`.
        label : str, optional
            Row name (default: a short description of the variant).
        """
        t0 = time.perf_counter()
        design = self.variant(nominal, controller)
        loop = self._loop_for(design)
        nom = design_nominal(design.nominal, loop.plant.nominal_ss(), design.source)
        gains = {k: getattr(design.controller, k) for k in RUNTIME_GAINS}
        p = loop.parameters_with(controller={"K": nom.K.ravel(), "C": np.array(design.nominal.C), **gains})
        result = loop.run(p=p, dt=self.dt, warn=self.warn)
        return _exploration(design, loop, nom, result, label or describe(design), t0)


def _exploration(design: Design, loop: ClosedLoop, nom: NominalDesign, result: SimResult, label: str, t0: float):
    A, B = loop.plant.A, loop.plant.B
    eig = _sorted(np.linalg.eigvals(A - B @ linear_gain(design, nom, A, B)))
    result = dataclasses.replace(result, name=label)
    return Exploration(label, design, nom, eig, result, metrics(result), time.perf_counter() - t0)


def explore(design: Design, label: str | None = None, dt: float | None = None, warn: bool = True) -> Exploration:
    """Evaluate a design as it stands (its own compiled loop and parameters, as `simulate` does).

    ``dt`` overrides the RK4 step (s); default the design's own choice. ``warn`` as in `Explorer`.
    """
    t0 = time.perf_counter()
    loop = closed_loop(design)
    return _exploration(design, loop, loop.nominal, loop.run(dt=dt, warn=warn), label or design.name, t0)


def describe(design: Design) -> str:
    """Return a short label of a design's u0 and sliding layer, e.g. ``qismc, mu k=5``."""
    n = design.nominal
    if n.method == "mu":
        u0 = f"mu k={n.k:g}"
    elif n.method == "place":
        im = n.poles_im or (0.0,) * len(n.poles)
        u0 = "place " + ", ".join(_fmt_complex(complex(r, i)) for r, i in zip(n.poles, im, strict=True) if i >= 0)
    else:
        u0 = "lqr Q=[" + ", ".join(f"{q:.3g}" for q in n.Q) + f"] R={n.R:.3g}"
    return f"{design.controller.kind}, {u0}"


def _fmt_complex(z: complex) -> str:
    if abs(z.imag) < 1e-12 * max(1.0, abs(z.real)):
        return f"{z.real:.4g}"
    return f"{z.real:.4g}{'+' if z.imag >= 0 else '-'}{abs(z.imag):.4g}j"


def notebook_design(path: str | Path, overrides: list[str] | dict[str, Any] | None = None) -> Design:
    """Load a design for a notebook, with the horizon from ``$HGDCTL_NOTEBOOK_HORIZON`` if set."""
    design = load_design(path, overrides)
    horizon = os.environ.get(HORIZON_ENV)
    if horizon:
        design = design.replace({"simulation.horizon": float(horizon)})
    return design


# -- side by side -----------------------------------------------------------------------
class Comparison:
    """Evaluated variants or designs side by side: one metrics table, overlaid plots, a pole map."""

    def __init__(self, items: Iterable[Exploration] = ()) -> None:
        self.items: dict[str, Exploration] = {}
        for item in items:
            self.add(item)

    def add(self, item: Exploration) -> str:
        """Add an evaluation under a unique label; return the label used."""
        label, i = item.label, 2
        while label in self.items:
            label, i = f"{item.label} ({i})", i + 1
        if label != item.label:
            item = dataclasses.replace(item, label=label, result=dataclasses.replace(item.result, name=label))
        self.items[label] = item
        return label

    def __len__(self) -> int:
        return len(self.items)

    @property
    def metrics(self) -> dict[str, Metrics]:
        """Metrics by label."""
        return {k: v.metrics for k, v in self.items.items()}

    def table(self) -> str:
        """Return the metrics as a Markdown table (conventions in the header)."""
        log = {v.metrics.log_period for v in self.items.values()}
        return format_table(self.metrics, log_period=log.pop() if len(log) == 1 else None)

    def to_json(self) -> dict[str, Any]:
        """Return the metrics rows as plain data (the ``compare.json`` payload)."""
        log = sorted({v.metrics.log_period for v in self.items.values()})
        rows = []
        for label, v in self.items.items():
            row = {
                "design": label,
                "name": v.design.name,
                "source": v.design.source,
                "status": v.result.status,
                "dt": v.result.dt,
                "log_period": v.metrics.log_period,
            }
            row.update({k: getattr(v.metrics, k) for k in KEYS})
            row["eigenvalues"] = [[float(z.real), float(z.imag)] for z in v.eigenvalues]
            rows.append(row)
        return {"conventions": conventions(log[0] if len(log) == 1 else None), "units": UNITS, "rows": rows}

    def figure_numbers(self) -> dict[str, int]:
        """The paper's figure numbers when the rows are its SMC, ISMC and QISMC on one scenario."""
        designs = [v.design for v in self.items.values()]
        kinds = sorted(d.controller.kind for d in designs)
        uncertain = {d.plant.uncertainty for d in designs}
        if kinds != ["ismc", "qismc", "smc"] or len(uncertain) != 1 or any(d.nominal.method != "mu" for d in designs):
            return {}
        flag = uncertain.pop()
        return {sig: n for (sig, unc), n in plotting.PAPER_FIGURES.items() if unc == flag}

    def figure(self, signals: Iterable[str] = ("e", "u", "s"), title: str | None = None):
        """Return the overlay of the runs (a matplotlib Figure)."""
        runs = {k: v.result for k, v in self.items.items()}
        return plotting.overlay_figure(runs, tuple(signals), title, self.figure_numbers())

    def pole_figure(self):
        """Return the pole map of every row (a matplotlib Figure)."""
        return plotting.pole_figure({k: v.eigenvalues for k, v in self.items.items()})

    def write(self, out: str | Path) -> list[Path]:
        """Write compare.md, compare.json and e.png, u.png, s.png, poles.png into ``out``."""
        out = Path(out)
        figs = self.figure_numbers()
        runs = {k: v.result for k, v in self.items.items()}
        written = [out / "compare.md", out / "compare.json"]
        atomic_write(written[0], self.table() + "\n")
        atomic_write(written[1], json.dumps(self.to_json(), indent=2))
        for sig in ("e", "u", "s"):
            written.append(plotting.plot_overlay(runs, out / f"{sig}.png", (sig,), None, figs))
        written.append(plotting.plot_poles({k: v.eigenvalues for k, v in self.items.items()}, out / "poles.png"))
        return written


def compare(designs: Iterable[Design]) -> Comparison:
    """Simulate each design as it stands (as `hgdctl simulate` does) and put them side by side."""
    return Comparison(explore(d) for d in designs)


# -- HTML -------------------------------------------------------------------------------
_CSS = """
body { font-family: sans-serif; font-size: 14px; color: #222; max-width: 1100px; margin: 1.5em auto; padding: 0 1em; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; }
h2 { font-size: 1.2em; border-bottom: 1px solid #bbb; margin-top: 1.6em; }
table { border-collapse: collapse; margin: 0.6em 0; } td, th { border: 1px solid #bbb; padding: 3px 8px; }
th { background: #eee; } td.num { text-align: right; font-family: monospace; }
.ok { color: #1a6b1a; font-weight: bold; } .bad { color: #a01010; font-weight: bold; }
.note { color: #555; font-style: italic; } pre { background: #f4f4f4; padding: 0.6em; overflow-x: auto; }
img { max-width: 100%; border: 1px solid #ddd; }
"""


def _num(x: float) -> str:
    return f"{x:.4g}" if isinstance(x, float | int | np.floating) else html.escape(str(x))


def metrics_html(rows: Mapping[str, Metrics]) -> str:
    """Return metrics as an HTML table (conventions above it)."""
    log = {m.log_period for m in rows.values()}
    head = "".join(f"<th>{html.escape(LABELS[k])} ({html.escape(UNITS[k])})</th>" for k in KEYS)
    body = "".join(
        f"<tr><td>{html.escape(name)}</td>"
        + "".join(f'<td class="num">{getattr(m, k):.4g}</td>' for k in KEYS)
        + "</tr>"
        for name, m in rows.items()
    )
    note = html.escape(conventions(log.pop() if len(log) == 1 else None))
    return f'<p class="note">{note}</p><table><tr><th>design</th>{head}</tr>{body}</table>'


def poles_html(nom: NominalDesign, eigenvalues: np.ndarray) -> str:
    """Return K and the closed-loop eigenvalues (with damping and natural frequency) as HTML."""
    k = ", ".join(f"{v:.6g}" for v in nom.K.ravel())
    rows = "".join(
        f'<tr><td class="num">{z.real:.5g}</td><td class="num">{z.imag:.5g}</td>'
        f'<td class="num">{-z.real / abs(z):.3g}</td><td class="num">{abs(z):.5g}</td></tr>'
        for z in eigenvalues
    )
    return (
        f"<p>method <b>{html.escape(nom.method)}</b>; u0 = -K x with K = [{k}]; "
        f"&beta;0 = {nom.beta0:g} V, &beta;1 = &#8214;K&#8214; = {nom.beta1:.5g} V per unit &#8214;x&#8214;</p>"
        "<table><tr><th>Re (1/s)</th><th>Im (rad/s)</th><th>damping</th><th>|&lambda;| (rad/s)</th></tr>"
        f"{rows}</table>"
    )


def _img(fig, alt: str) -> str:
    data = base64.b64encode(plotting.png_bytes(fig)).decode("ascii")
    return f'<p><img alt="{html.escape(alt)}" src="data:image/png;base64,{data}"></p>'


def available(module: str) -> bool:
    """Whether an optional stage (``hgdctl.verify``, ``hgdctl.codegen``) is installed."""
    try:
        return importlib.util.find_spec(module) is not None
    except (ImportError, ValueError):
        return False


def summarize(obj: Any) -> dict[str, Any]:
    """Return the scalar and short fields of a result record (dataclass or object) for display."""
    if dataclasses.is_dataclass(obj):
        items = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj)}
    elif isinstance(obj, Mapping):
        items = dict(obj)
    else:
        items = {k: v for k, v in vars(obj).items() if not k.startswith("_")} if hasattr(obj, "__dict__") else {}
    out = {}
    for k, v in items.items():
        if isinstance(v, bool | int | float | str | Path | np.floating | np.integer):
            out[k] = v
        elif isinstance(v, list | tuple) and len(v) <= 12 and all(isinstance(x, str | Path | int | float) for x in v):
            out[k] = ", ".join(str(x) for x in v)
        elif dataclasses.is_dataclass(v) or isinstance(v, Mapping):
            out.update({f"{k}.{kk}": vv for kk, vv in summarize(v).items()})
    return out


def kv_html(items: Mapping[str, Any]) -> str:
    """Return a two-column HTML table of names and values."""
    rows = "".join(f"<tr><th>{html.escape(str(k))}</th><td>{_num(v)}</td></tr>" for k, v in items.items())
    return f"<table>{rows}</table>"


def verification_html(design: Design) -> str:
    """Return the gain-condition verdicts of ``hgdctl.verify`` as HTML, or a note why there are none."""
    if not available("hgdctl.verify"):
        return '<p class="note">Gain verification (hgdctl.verify) is not installed in this build.</p>'
    verify = importlib.import_module("hgdctl.verify")
    try:
        rep = verify.verify(design)
    except HgdctlError as exc:
        return f'<p class="note">Not verified: {html.escape(str(exc))}</p>'
    rows = []
    for c in rep.conditions:
        verdict = '<span class="ok">holds</span>' if c.holds else '<span class="bad">violated</span>'
        mg = "" if getattr(c, "min_gain", None) is None else _num(c.min_gain)
        rows.append(
            f"<tr><td>{html.escape(str(c.id))}</td><td>{verdict}</td><td class='num'>{_num(c.margin)}</td>"
            f"<td class='num'>{mg}</td><td>{html.escape(str(getattr(c, 'method', '')))}</td>"
            f"<td>{html.escape(str(getattr(c, 'text', '')))}</td></tr>"
        )
    overall = "all conditions hold" if rep.all_hold else "at least one condition is violated"
    return (
        f"<p><b>{overall}</b> (region {html.escape(str(getattr(rep, 'region', '')))})</p><table><tr><th>id</th>"
        "<th>verdict</th><th>margin</th><th>min gain</th><th>method</th><th>condition</th></tr>"
        + "".join(rows)
        + "</table>"
    )


def export_html(design: Design, ts: float = DEFAULT_EXPORT_TS) -> str:
    """Return the C export summary and closed-loop C check of ``hgdctl.codegen`` as HTML, or a note."""
    if not available("hgdctl.codegen"):
        return '<p class="note">C export (hgdctl.codegen) is not installed in this build.</p>'
    codegen = importlib.import_module("hgdctl.codegen")
    sampled = design if design.simulation.ts > 0 else design.replace({"simulation.ts": ts})
    parts = [f"<p>controller period Ts = {sampled.simulation.ts:g} s</p>"]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            res = codegen.export(sampled, tmp, real="double")
            # The files live in a temporary folder: show their names, not the vanished paths.
            files = {k: Path(v).name if str(v).startswith(tmp) else v for k, v in summarize(res).items()}
            files.pop("out_dir", None)
            parts.append("<h3>exported files</h3>" + kv_html(files))
            sil = codegen.sil_check(sampled)
            parts.append("<h3>closed-loop C check</h3>" + kv_html(summarize(sil)))
    except HgdctlError as exc:
        parts.append(f'<p class="note">Not exported: {html.escape(str(exc))}</p>')
    return "".join(parts)


def report_html(design: Design, verify: bool = True, export: bool = True, export_ts: float = DEFAULT_EXPORT_TS) -> str:
    """Return the design review page: design, nominal poles, metrics, figures, verdicts, export.

    The page is self-contained: figures are embedded as base64 PNG, no external resource.
    """
    ex = explore(design)
    title = f"hgdctl design report: {design.name}"
    m = ex.metrics
    sections = [
        f"<h1>{html.escape(title)}</h1>",
        f"<p>{html.escape(design.description)}</p>" if design.description else "",
        f'<p class="note">source {html.escape(design.source)}; design digest {design.digest()[:16]}; '
        f"written {datetime.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}</p>",
        "<h2>Metrics</h2>",
        f"<p>run status <b>{html.escape(ex.result.status)}</b>, RK4 step dt = {ex.result.dt:.3g} s, controller "
        f"period ts = {ex.result.ts:g} s, horizon {design.simulation.horizon:g} s</p>",
        metrics_html({design.name: m}),
        "<h2>Closed-loop run</h2>",
        _img(plotting.overlay_figure({design.name: ex.result}, ("e", "u", "s")), "e, u and s against time"),
        "<h2>Nominal law u0 and closed-loop eigenvalues</h2>",
        poles_html(ex.nominal, ex.eigenvalues),
        _img(plotting.pole_figure({design.name: ex.eigenvalues}), "pole map"),
        "<h2>Gain verification</h2>",
        verification_html(design) if verify else '<p class="note">skipped (--no-verify)</p>',
        "<h2>C export</h2>",
        export_html(design, export_ts) if export else '<p class="note">skipped (--no-export)</p>',
        "<h2>Design (resolved)</h2>",
        f"<pre>{html.escape(to_toml(design))}</pre>",
    ]
    return (
        f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
        f"<style>{_CSS}</style></head><body>\n" + "\n".join(s for s in sections if s) + "\n</body></html>\n"
    )


# -- command line -----------------------------------------------------------------------
def register(sub: argparse._SubParsersAction) -> None:
    """Add ``compare`` and ``report``."""
    from .cli import add_design_arguments

    p = sub.add_parser(
        "compare",
        help="compare designs side by side (metrics table, overlaid e, u, s)",
        description=(
            "Simulate each DESIGN and write one metrics table (compare.md, compare.json) and overlaid plots "
            "of e, u and s (e.png, u.png, s.png) with a pole map (poles.png)."
        ),
    )
    add_design_arguments(p, many=True)
    p.add_argument("--out", default="compare-out", metavar="DIR", help="output folder (default: %(default)s)")
    p.set_defaults(handler=run_compare)

    p = sub.add_parser(
        "report",
        help="write a self-contained HTML design report",
        description=(
            "Write one HTML page (figures embedded) with the design, nominal poles, metrics, gain-verification "
            "verdicts and C export summary, for a design review."
        ),
    )
    add_design_arguments(p)
    p.add_argument("-o", "--output", required=True, metavar="FILE.html", help="HTML file to write")
    p.add_argument("--no-verify", action="store_true", help="leave out the gain verification")
    p.add_argument("--no-export", action="store_true", help="leave out the C export and its closed-loop check")
    p.add_argument(
        "--export-ts",
        type=float,
        default=DEFAULT_EXPORT_TS,
        metavar="SECONDS",
        help="controller period of the export when the design is continuous (default: %(default)g)",
    )
    p.set_defaults(handler=run_report)


def run_compare(args: argparse.Namespace) -> int:
    """Handle ``hgdctl compare``."""
    designs = [load_design(path, args.overrides) for path in args.design]  # validate all before running
    comp = compare(designs)
    print(comp.table())
    for path in comp.write(args.out):
        print(f"wrote {path}")
    return 0 if all(v.result.status == "ok" for v in comp.items.values()) else 1


def run_report(args: argparse.Namespace) -> int:
    """Handle ``hgdctl report``."""
    out = Path(args.output)
    if out.suffix.lower() not in (".html", ".htm"):
        raise HgdctlError(f"-o {out}: the report is HTML; name the file FILE.html")
    if not (args.export_ts > 0 and math.isfinite(args.export_ts)):
        raise HgdctlError(f"--export-ts {args.export_ts:g}: must be a positive controller period (s), e.g. 1e-5")
    design = load_design(args.design, args.overrides)
    atomic_write(
        out, report_html(design, verify=not args.no_verify, export=not args.no_export, export_ts=args.export_ts)
    )
    print(f"wrote {out}")
    return 0


# -- widgets (notebooks) ----------------------------------------------------------------
def _widgets():
    try:
        import ipywidgets
    except ModuleNotFoundError:  # pragma: no cover - optional dependency
        raise HgdctlError("the interactive panels need ipywidgets: pip install 'hgdctl[notebooks]'") from None
    return ipywidgets


#: Pole layout of the place sliders when the base eigenvalues are not one pair and two reals (1/s).
DEFAULT_POLES = (complex(-150.0, 5000.0), -2400.0, -60.0)


def _pole_layout(eig: np.ndarray) -> tuple[complex, float, float]:
    pairs = [z for z in eig if z.imag > 0]
    reals = sorted((z.real for z in eig if z.imag == 0), reverse=True)
    if len(pairs) == 1 and len(reals) == 2:
        return pairs[0], reals[1], reals[0]
    return DEFAULT_POLES  # type: ignore[return-value]


class U0Panel:
    """Sliders for u0 (poles, LQR weights, mu rate), live e, u, pole map and metrics, and a compare button.

    Every slider change calls `update`, which evaluates the variant with the `Explorer`
    and redraws; `add_current` puts the last variant into `comparison`. ``panel.widget``
    is the box to display.
    """

    def __init__(self, explorer: Explorer) -> None:
        w = _widgets()
        self.explorer = explorer
        self.comparison = Comparison()
        self.last: Exploration | None = None
        base = explorer.base.nominal
        pair, fast, slow = _pole_layout(explorer.loop.nominal.poles)
        opts = {"continuous_update": False, "style": {"description_width": "11em"}, "layout": {"width": "32em"}}
        self.method = w.ToggleButtons(options=["mu", "place", "lqr"], value=base.method, description="u0 method")
        self.sliders = {
            "k": w.FloatLogSlider(value=base.k, base=10, min=-1, max=3, description="mu rate k (1/s)", **opts),
            "pair_re": w.FloatSlider(value=pair.real, min=-3000.0, max=-1.0, description="pair Re (1/s)", **opts),
            "pair_im": w.FloatSlider(value=pair.imag, min=0.0, max=10000.0, description="pair Im (rad/s)", **opts),
            "fast": w.FloatSlider(value=fast, min=-10000.0, max=-1.0, description="real pole 1 (1/s)", **opts),
            "slow": w.FloatSlider(value=slow, min=-1000.0, max=-0.5, description="real pole 2 (1/s)", **opts),
            "R": w.FloatLogSlider(value=base.R, base=10, min=-10, max=2, description="LQR R (1/V²)", **opts),
        }
        for i, (name, q) in enumerate(zip(("q_m", "dq_m", "q_l", "dq_l"), base.Q, strict=True)):
            self.sliders[f"Q{i}"] = w.FloatLogSlider(
                value=q, base=10, min=-4, max=12, description=f"LQR Q {name}", **opts
            )
        self.button = w.Button(description="add to comparison", icon="plus")
        self.plot = w.Image(format="png")
        self.poles = w.Image(format="png")
        self.table = w.HTML()
        self.compared = w.HTML()
        self.status = w.HTML()
        self.method.observe(self._changed, names="value")
        for s in self.sliders.values():
            s.observe(self._changed, names="value")
        self.button.on_click(lambda _: self.add_current())
        self.widget = w.VBox(
            [
                self.method,
                w.HBox([w.VBox(list(self.sliders.values())), self.poles]),
                self.status,
                self.table,
                self.plot,
                self.button,
                self.compared,
            ]
        )
        self.update()

    def nominal_overrides(self) -> dict[str, Any]:
        """Return the nominal overrides that the widgets currently describe."""
        v = {k: s.value for k, s in self.sliders.items()}
        if self.method.value == "mu":
            return mu_variant(v["k"])
        if self.method.value == "place":
            pair = complex(v["pair_re"], v["pair_im"])
            return place_variant([pair, pair.conjugate(), v["fast"], v["slow"]])
        return lqr_variant([v[f"Q{i}"] for i in range(4)], v["R"])

    def _changed(self, _change: dict) -> None:
        self.update()

    def update(self) -> Exploration | None:
        """Evaluate the current variant and redraw; on a bad variant show the message, keep the last plots."""
        try:
            ex = self.explorer.evaluate(self.nominal_overrides())
        except HgdctlError as exc:
            self.status.value = f"<b style='color:#a01010'>{html.escape(str(exc))}</b>"
            return None
        self.last = ex
        self.status.value = (
            f"{html.escape(ex.label)}: {ex.result.status}, evaluated in {ex.elapsed * 1e3:.0f} ms; "
            "eigenvalues " + ", ".join(_fmt_complex(z) for z in ex.eigenvalues) + " (1/s)"
        )
        self.table.value = metrics_html({ex.label: ex.metrics})
        self.plot.value = plotting.png_bytes(plotting.overlay_figure({ex.label: ex.result}, ("e", "u")))
        poles = {k: v.eigenvalues for k, v in self.comparison.items.items()} | {"current": ex.eigenvalues}
        self.poles.value = plotting.png_bytes(plotting.pole_figure(poles))
        return ex

    def add_current(self) -> str | None:
        """Add the last evaluated variant to the comparison; return its label."""
        if self.last is None:
            return None
        label = self.comparison.add(self.last)
        self.compared.value = metrics_html(self.comparison.metrics)
        return label


class LayerPanel:
    """SMC, ISMC and QISMC on the same u0: epsilon and gains on sliders, overlays, metrics, verdicts.

    The gain-condition verdicts of the QISMC row come from ``hgdctl.verify`` when it is installed.
    """

    KINDS = ("smc", "ismc", "qismc")

    def __init__(self, explorer: Explorer, verify: bool = True) -> None:
        w = _widgets()
        self.explorer = explorer
        self.verify = verify and available("hgdctl.verify")
        c = explorer.base.controller
        opts = {"continuous_update": False, "style": {"description_width": "11em"}, "layout": {"width": "32em"}}
        self.sliders = {
            "epsilon": w.FloatLogSlider(value=c.epsilon, base=10, min=-3, max=2, description="ε (units of s)", **opts),
            "lambda0": w.FloatLogSlider(value=c.lambda0, base=10, min=-1, max=4, description="QISMC λ0 (1/s)", **opts),
            "eta0": w.FloatLogSlider(value=c.eta0, base=10, min=-2, max=3, description="QISMC η0", **opts),
            "eta1": w.FloatSlider(value=c.eta1, min=0.0, max=20.0, description="QISMC η1", **opts),
            "ismc_rho": w.FloatLogSlider(value=c.ismc_rho, base=10, min=-2, max=3, description="ISMC ρ (V)", **opts),
            "smc_k": w.FloatLogSlider(value=c.smc_k, base=10, min=-1, max=3, description="SMC k (1/s)", **opts),
            "smc_eta": w.FloatLogSlider(value=c.smc_eta, base=10, min=-2, max=3, description="SMC η", **opts),
        }
        self.plot = w.Image(format="png")
        self.table = w.HTML()
        self.verdicts = w.HTML()
        for s in self.sliders.values():
            s.observe(lambda _c: self.update(), names="value")
        self.widget = w.VBox([w.VBox(list(self.sliders.values())), self.table, self.plot, self.verdicts])
        self.comparison = Comparison()
        self.update()

    def gains(self) -> dict[str, float]:
        """Return the sliding-layer gains that the sliders currently describe."""
        return {k: float(s.value) for k, s in self.sliders.items()}

    def update(self) -> Comparison:
        """Evaluate the three layers with the current gains and redraw."""
        g = self.gains()
        self.comparison = Comparison(self.explorer.evaluate(controller={**g, "kind": k}, label=k) for k in self.KINDS)
        self.table.value = metrics_html(self.comparison.metrics)
        self.plot.value = plotting.png_bytes(self.comparison.figure(("e", "u", "s")))
        if self.verify:
            self.verdicts.value = verification_html(self.comparison.items["qismc"].design)
        else:
            self.verdicts.value = (
                '<p class="note">Gain verification (hgdctl.verify) is not installed in this build.</p>'
            )
        return self.comparison
