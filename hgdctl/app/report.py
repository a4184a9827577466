"""The design report: one self-contained HTML page for a design review (``hgdctl report``).

Metrics and the run's e, u, s; K, beta0, beta1 and the closed-loop eigenvalues with a pole
map; the gain-verification verdicts; the C export summary and its closed-loop check; the
resolved design. Figures are embedded as PNG, so the page needs nothing else.
"""

from __future__ import annotations

import base64
import dataclasses
import datetime
import html
import importlib
import importlib.util
import tempfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from hgdctl.app import plotting
from hgdctl.app.explore import explore
from hgdctl.app.options import DEFAULT_EXPORT_TS
from hgdctl.config.design import Design, to_toml
from hgdctl.control.nominal import NominalDesign
from hgdctl.core.errors import HgdctlError
from hgdctl.sim.metrics import KEYS, LABELS, UNITS, Metrics, conventions, peak_source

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
    note = html.escape(conventions(log.pop() if len(log) == 1 else None, peak_source(list(rows.values()))))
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
    """Whether an optional stage (``hgdctl.analysis.verify``, ``hgdctl.codegen.export``) is installed."""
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
    """Return the gain-condition verdicts of ``hgdctl.analysis.verify`` as HTML, or a note why there are none."""
    if not available("hgdctl.config.verifying"):
        return '<p class="note">Gain verification (hgdctl.analysis.verify) is not installed in this build.</p>'
    verify = importlib.import_module("hgdctl.config.verifying")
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
    """Return the C export summary and closed-loop C check of ``hgdctl.codegen.export`` as HTML, or a note."""
    if not available("hgdctl.config.exporting"):
        return '<p class="note">C export (hgdctl.codegen.export) is not installed in this build.</p>'
    codegen = importlib.import_module("hgdctl.config.exporting")
    sampled = design if design.simulation.ts > 0 else design.replace({"simulation.ts": ts})
    parts = [f"<p>controller period Ts = {sampled.simulation.ts:g} s</p>"]
    try:
        with tempfile.TemporaryDirectory() as tmp:
            res = codegen.export_files(sampled, tmp, real="double")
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
        f"<p>run status <b>{html.escape(ex.result.status)}</b>, {html.escape(ex.result.integration)}, controller "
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
