"""[7] C export of the sampled-data controller step, its build, and the software-in-the-loop check.

`export` writes ``<name>.h``, ``<name>.c``, ``<name>.json`` and ``<name>_main.c``. The C
arithmetic is CasADi's code generation of the very SX function the simulator runs
(``closed_loop(design).controller.function("step")`` and ``"init"``), with the parameter
vector as a ``static const`` array passed to it exactly as the simulator passes it at
run time; so the exported step and the simulated step agree bit for bit in double.

`sil_check` compiles the exported files (strict flags), drives the C step through
``ctypes`` in closed loop with the nonlinear plant integrated exactly as the simulator
does it (RK4 steps of ``ClosedLoop.plant_step`` with the input held over each period),
and compares with `ClosedLoop.run`; it also compares the C step with the symbolic
function at random states.
"""

from __future__ import annotations

import argparse
import ctypes
import hashlib
import json
import math
import os
import re
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from string import Template

import casadi as ca
import numpy as np

from hgdctl.codegen import ctemplates as T
from hgdctl.config.design import Design, DesignError
from hgdctl.core.cbuild import build_library, compiler, generate
from hgdctl.core.errors import HgdctlError
from hgdctl.core.version import __version__
from hgdctl.sim.closedloop import ClosedLoop, SimResult, _flatten, closed_loop
from hgdctl.sim.metrics import KEYS, Metrics, metrics

#: Flags every exported file must compile with (the firmware contract: strict C99, no warnings).
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")
REALS = ("double", "float")
INTEGRATIONS = ("exact", "euler")

#: Double export: max relative difference on u and x over the closed-loop run.
SIL_TOL_DOUBLE = 1e-9
#: Float export, closed loop: max relative difference on u and x (measured, see the README).
SIL_TOL_FLOAT = 5e-2
#: Float export: metrics must agree to 3 significant digits, |a - b| <= this * |b| ...
METRIC_RTOL_FLOAT = 1e-3
#: ... or, for the error and time metrics, |a - b| <= this times |e(0)| (error metrics) or the
#: horizon (settling time): the float resolution of a regulated error near 0.
METRIC_FLOOR_FLOAT = 1e-5
#: The float check runs on the smooth scenario: the nonlinear plant is chaotically sensitive (README, Simulation).
SMOOTH = {"plant.friction": False, "plant.backlash": "none"}
#: C step vs the symbolic (double) function at random states, relative to each output's range.
RANDOM_TOL_DOUBLE = 1e-12
RANDOM_TOL_FLOAT = 5e-4
#: Random states of the step check.
RANDOM_POINTS = 500


@dataclass(frozen=True)
class ExportResult:
    """Files written by `export`.

    Attributes
    ----------
    name : str
        Design name, the prefix of every file and C symbol.
    out_dir : Path
    files : dict
        ``header``, ``source``, ``json``, ``main`` -> path.
    hash : str
        SHA-256 of the JSON record (without its ``hash`` field), also atop both C files.
    real : str
        ``double`` or ``float``.
    ts : float
        Sampling period (s).
    integration : str
        Surface-integral update, ``exact`` or ``euler``.
    """

    name: str
    out_dir: Path
    files: dict[str, Path]
    hash: str
    real: str
    ts: float
    integration: str


@dataclass(frozen=True)
class SilReport:
    """Result of the software-in-the-loop check of an export.

    Attributes
    ----------
    name, real : str
    rel_u, rel_x : float
        Max over the run of |C - Python| divided by the max |Python| of the signal (per state for x).
    random_err : dict
        Per output of the step (u, z_next, s, u0, u1): max |C - symbolic| over the random states,
        divided by that output's max |symbolic|.
    metrics_c, metrics_py : Metrics
        Metrics of the C closed loop and of the Python sampled-data simulation.
    metric_rel : dict
        Relative difference of each metric.
    tol_sil, tol_random, tol_metrics : float
        Tolerances applied (``tol_metrics`` is 0 for double: not a criterion there).
    passed : bool
    samples : int
        Controller samples in the run.
    status : str
        The C run's status (``ok``, or the first non-zero return code).
    scenario : str
        ``design``, or for float the smooth variant the closed loop was checked on.
    floor : tuple of str
        Float: metrics whose difference is below `METRIC_FLOOR_FLOAT` times their scale (counted equal).
    """

    name: str
    real: str
    rel_u: float
    rel_x: float
    random_err: dict[str, float]
    metrics_c: Metrics
    metrics_py: Metrics
    metric_rel: dict[str, float]
    tol_sil: float
    tol_random: float
    tol_metrics: float
    passed: bool
    samples: int
    status: str = "ok"
    scenario: str = "design"
    floor: tuple[str, ...] = ()
    result_c: SimResult | None = field(default=None, repr=False)

    def summary(self) -> str:
        """Return a few lines for the terminal."""
        verdict = "PASS" if self.passed else "FAIL"
        rnd = max(self.random_err.values())
        lines = [
            f"{self.name} ({self.real}): SIL check {verdict} over {self.samples} samples, C run {self.status}, "
            f"scenario {self.scenario}",
            f"  closed loop: max rel diff u {self.rel_u:.3g}, x {self.rel_x:.3g} (tolerance {self.tol_sil:g})",
            f"  step vs symbolic at {RANDOM_POINTS} random states: max rel diff {rnd:.3g} (tolerance "
            f"{self.tol_random:g})",
            "  metric            C               Python          rel diff",
        ]
        for k in KEYS:
            lines.append(
                f"  {k:<17} {getattr(self.metrics_c, k):<15.8g} {getattr(self.metrics_py, k):<15.8g} "
                f"{self.metric_rel[k]:.3g}"
            )
        if self.tol_metrics:
            lines.append(f"  metrics tolerance (3 significant digits): {self.tol_metrics:g}")
        if self.floor:
            lines.append(
                f"  below float resolution ({METRIC_FLOOR_FLOAT:g} x |e(0)| or horizon), counted equal: "
                + ", ".join(self.floor)
            )
        return "\n".join(lines)


# -- export -----------------------------------------------------------------------------
def export_design(design: Design, ts: float | None = None, integration: str | None = None) -> Design:
    """Return the design with the export's period and integration applied and checked."""
    overrides: dict = {}
    if ts is not None:
        overrides["simulation.ts"] = float(ts)
    if integration is not None:
        if integration not in INTEGRATIONS:
            raise DesignError("--integration", "controller.integration", f"{integration!r}: use exact or euler")
        overrides["controller.integration"] = integration
    d = design.replace(overrides) if overrides else design
    if not d.simulation.ts > 0:
        raise DesignError(
            d.source,
            "simulation.ts",
            "is 0 (continuous time); the C step needs a sampling period: pass --ts SECONDS (e.g. --ts 1e-5)",
        )
    return d


def _record(design: Design, real: str) -> tuple[dict, str]:
    rec = {
        "name": design.name,
        "real": real,
        "ts": design.simulation.ts,
        "integration": design.controller.integration,
        "generator": {"hgdctl": __version__, "casadi": ca.__version__},
        "design_sha256": design.digest(),
        "design": design.to_dict(),
    }
    return rec, record_hash(rec)


def record_hash(rec: dict) -> str:
    """SHA-256 of a JSON record without its ``hash`` key (sorted keys, no spaces)."""
    body = {k: v for k, v in rec.items() if k != "hash"}
    return hashlib.sha256(json.dumps(body, sort_keys=True, separators=(",", ":")).encode()).hexdigest()


def _literal(v: float, real: str) -> str:
    text = repr(float(v))
    if not math.isfinite(v):
        raise HgdctlError(f"parameter value {v} is not finite")
    return text + ("f" if real == "float" and "e" not in text and "." in text else "")


def _texts(design: Design, real: str) -> tuple[dict[str, str], str]:
    """Return {file suffix: text} of an export and the hash."""
    cl = closed_loop(design)
    ct = cl.controller
    name = design.name
    rec, digest = _record(design, real)
    step = _flatten(f"{name}_casadi_step", ct.function("step"))
    init = _flatten(f"{name}_casadi_init", ct.function("init"))
    casadi_c = generate_code([step, init], name)
    subs = {
        "name": name,
        "NAME": name.upper(),
        "real": real,
        "hash": digest,
        "version": __version__,
        "casadi_version": ca.__version__,
        "kind": design.controller.kind,
        "integration": design.controller.integration,
        "ts_literal": repr(design.simulation.ts),
    }
    fields = "\n".join(f"  {Template(t).substitute(subs)} {f}; /* {c} */" for f, t, c in T.STATE_FIELDS)
    codes = "\n".join(f"/** {c} */\n#define {name.upper()}_{n} {v}" for n, v, c in T.RETURN_CODES)
    values = ct.params.values
    params = ",\n".join("  " + ", ".join(repr(float(v)) for v in values[i : i + 4]) for i in range(0, len(values), 4))
    doc = ", ".join(f"{n} {sh[0]}x{sh[1]}" for n, sh in zip(ct.params.names, ct.params.shapes, strict=True))
    sizes = {
        "sz_arg": max(step.sz_arg(), init.sz_arg()),
        "sz_res": max(step.sz_res(), init.sz_res()),
        "sz_iw": max(step.sz_iw(), init.sz_iw()),
        "sz_w": max(step.sz_w(), init.sz_w()),
    }
    huge = "DBL_MAX" if real == "double" else "FLT_MAX"
    x0 = ", ".join(repr(float(v)) for v in design.simulation.x0)
    header = Template(T.HEADER).substitute(subs, fields=fields, codes=codes)
    source = (
        Template(T.SOURCE_HEAD).substitute(subs)
        + casadi_c
        + Template(T.SOURCE_TAIL).substitute(subs, params=params, np=len(values), params_doc=doc, **sizes)
    )
    main = Template(T.MAIN).substitute(subs, x0=x0, huge=huge)
    json_text = json.dumps({**rec, "hash": digest}, indent=2) + "\n"
    return {".h": header, ".c": source, ".json": json_text, "_main.c": main}, digest


def generate_code(functions: list[ca.Function], name: str) -> str:
    """Return CasADi's C of ``functions`` (internal symbols prefixed with ``name``), real type ``<name>_real``."""
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_real": f"{name}_real", "casadi_int": "int"})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        text = (Path(tmp) / f"{name}.c").read_text()
    return _void_parameters(text)


_SIGNATURE = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )[^;=(]*\(([^()]*)\)\s*\{\s*$")


def _void_parameters(text: str) -> str:
    """Mark every parameter of CasADi's functions as used (its runtime API keeps unused ones; -Wextra flags them)."""
    lines = []
    for line in text.splitlines():
        lines.append(line)
        m = _SIGNATURE.match(line)
        if m and m.group(1).strip() not in ("", "void"):
            names = [re.findall(r"\w+", part)[-1] for part in m.group(1).split(",")]
            lines.append("  " + " ".join(f"(void){n};" for n in names))
    return "\n".join(lines) + "\n"


def _cc(args: list[str], what: str, cwd: Path | None = None) -> None:
    cc = compiler()
    proc = subprocess.run([cc, *args], capture_output=True, text=True, cwd=cwd)
    if proc.returncode != 0:
        lines = proc.stderr.strip().splitlines() or ["(no output)"]
        first = next((ln for ln in lines if "error" in ln), lines[0])
        raise HgdctlError(f"{cc} failed on {what}: {first.strip()}")


def export(
    design: Design,
    out_dir: str | Path,
    real: str = "double",
    ts: float | None = None,
    integration: str | None = None,
) -> ExportResult:
    """Write the C export of a design's controller step and return what was written.

    Parameters
    ----------
    design : Design
        A validated design; its ``name`` prefixes the files and the C symbols.
    out_dir : path
        Output folder (created). Files appear only after they compiled with `STRICT_FLAGS`.
    real : {"double", "float"}
        The C floating-point type ``<name>_real``.
    ts : float, optional
        Sampling period (s); default ``simulation.ts`` (must then be > 0).
    integration : {"exact", "euler"}, optional
        Surface-integral update (README, Simulation); default ``controller.integration``.
    """
    if real not in REALS:
        raise HgdctlError(f"--real {real!r}: use double or float")
    d = export_design(design, ts, integration)
    compiler()  # fail early, before anything is generated or written
    texts, digest = _texts(d, real)
    out = Path(out_dir)
    out.parent.mkdir(parents=True, exist_ok=True)
    name = d.name
    with tempfile.TemporaryDirectory(dir=out.parent, prefix=f".{out.name}.") as tmp:
        tmp_dir = Path(tmp)
        for suffix, text in texts.items():
            (tmp_dir / f"{name}{suffix}").write_text(text)
        # Prove the contract before publishing: strict compile of the step and the harness.
        _cc([*STRICT_FLAGS, f"{name}_main.c", f"{name}.c", "-lm", "-o", "harness"], f"{name}.c", cwd=tmp_dir)
        (tmp_dir / "harness").unlink()
        out.mkdir(parents=True, exist_ok=True)
        files = {}
        for key, suffix in (("header", ".h"), ("source", ".c"), ("main", "_main.c"), ("json", ".json")):
            target = out / f"{name}{suffix}"
            os.replace(tmp_dir / f"{name}{suffix}", target)
            files[key] = target
    return ExportResult(name, out, files, digest, real, d.simulation.ts, d.controller.integration)


# -- loading an export --------------------------------------------------------------------
def state_struct(real: str) -> type[ctypes.Structure]:
    """Return the ctypes mirror of ``<name>_state`` (from the same field list as the header)."""
    ctype = {"double": ctypes.c_double, "float": ctypes.c_float}[real]
    kinds = {"_real": ctype, "unsigned long": ctypes.c_ulong, "int": ctypes.c_int}
    fields = [(f, next(v for k, v in kinds.items() if t.endswith(k))) for f, t, _ in T.STATE_FIELDS]
    return type(f"State_{real}", (ctypes.Structure,), {"_fields_": fields})


class CompiledExport:
    """An export compiled (strict flags, shared library) and loaded through ctypes."""

    def __init__(self, exported: ExportResult) -> None:
        self.exported = exported
        name = exported.name
        source = exported.files["source"].read_text()
        # The header is included by name: compile a copy with the header inlined.
        header = exported.files["header"].read_text()
        single = source.replace(f'#include "{name}.h"', header, 1)
        self.lib = build_library(single, f"{name}_export", flags=(*STRICT_FLAGS, "-fPIC", "-shared"))
        self.real = ctypes.c_double if exported.real == "double" else ctypes.c_float
        self.dtype = np.float64 if exported.real == "double" else np.float32
        self.State = state_struct(exported.real)
        vec = ctypes.POINTER(self.real)
        self.init_fn = getattr(self.lib, f"{name}_init")
        self.init_fn.argtypes = [ctypes.POINTER(self.State), vec]
        self.init_fn.restype = ctypes.c_int
        self.step_fn = getattr(self.lib, f"{name}_step")
        self.step_fn.argtypes = [ctypes.POINTER(self.State), vec, vec]
        self.step_fn.restype = ctypes.c_int


_PLANT_DRIVER = r"""
int hgd_plant_advance(double* x, const double* pe, double h, long n) {
  double xn[6];
  const casadi_real* arg[SZ_ARG]; casadi_real* res[SZ_RES];
  casadi_int iw[SZ_IW + 1]; casadi_real work[SZ_W + 1];
  for (long i = 0; i < n; ++i) {
    arg[0] = x; arg[1] = pe; arg[2] = &h; res[0] = xn;
    plant_step(arg, res, iw, work, 0);
    for (int j = 0; j < 6; ++j) x[j] = xn[j];
  }
  return 0;
}
"""


def _plant_library(cl: ClosedLoop) -> ctypes.CDLL:
    f = _flatten("plant_step", cl.plant_step)
    sizes = {"SZ_ARG": f.sz_arg(), "SZ_RES": f.sz_res(), "SZ_IW": f.sz_iw(), "SZ_W": f.sz_w()}
    source = generate([f], "hgdplant") + "".join(f"#define {k} {v}\n" for k, v in sizes.items()) + _PLANT_DRIVER
    lib = build_library(source, "hgdplant")
    dbl = ctypes.POINTER(ctypes.c_double)
    lib.hgd_plant_advance.argtypes = [dbl, dbl, ctypes.c_double, ctypes.c_long]
    lib.hgd_plant_advance.restype = ctypes.c_int
    return lib


# -- software-in-the-loop check -----------------------------------------------------------------
def run_c(design: Design, compiled: CompiledExport) -> tuple[SimResult, int]:
    """Closed loop of the compiled C step with the plant, logged like `ClosedLoop.run`; also the sample count."""
    cl = closed_loop(design)
    sim = design.simulation
    h, n_log, m, n_sub = cl.timing()
    dphi = cl.plant.dphi_sequence(n_log, sim.log_period)
    pp = cl.plant.params.values
    pe = np.zeros(cl.n_plant + 2)
    pe[: cl.n_plant] = pp
    x = np.zeros(6)
    x[:4] = sim.x0
    c = compiled
    st = c.State()
    xr = (c.real * 4)()
    u = c.real(0.0)
    xr[:] = [float(v) for v in np.asarray(sim.x0, dtype=c.dtype)]
    rc = c.init_fn(ctypes.byref(st), xr)
    if rc != 0:
        raise HgdctlError(f"{design.name}_init returned {rc} at simulation.x0")
    plant = _plant_library(cl)
    xp = x.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    pep = pe.ctypes.data_as(ctypes.POINTER(ctypes.c_double))
    W = np.zeros((n_log + 1, 7))
    L = np.zeros((n_log + 1, 4))
    status, samples = "ok", 0
    n = n_log + 1
    for k in range(n_log + 1):
        W[k] = [*x[:4], st.z, x[4], x[5]]
        for j in range(m):
            xr[:] = x[:4].tolist()
            rc = c.step_fn(ctypes.byref(st), xr, ctypes.byref(u))
            samples += 1
            if j == 0:
                L[k] = [u.value, st.s, st.u0, st.u1]
            if rc != 0:
                status, n = f"step returned {rc}", k + 1
                break
            if k == n_log:
                break
            pe[-2], pe[-1] = dphi[k], u.value
            plant.hgd_plant_advance(xp, pep, h, n_sub)
        if status != "ok":
            break
    W, L = W[:n].T, L[:n].T
    res = SimResult.from_logs(
        W, (L[0], L[1], L[2], L[3]), cl.plant.r, h, sim.ts, sim.log_period, status, name=design.name
    )
    return res, samples


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    """Max |a - b| over the last axis divided by max |b| (per row), worst row."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    if a.shape != b.shape:
        return math.inf
    scale = np.maximum(np.max(np.abs(b), axis=1), np.finfo(float).tiny)
    return float(np.max(np.max(np.abs(a - b), axis=1) / scale))


def random_step_check(
    design: Design, compiled: CompiledExport, ref: SimResult, n: int = RANDOM_POINTS, seed: int = 0
) -> dict[str, float]:
    """Compare the C step with the symbolic step at random (x, z); return the relative error per output.

    x is uniform in 1.5 times the box of the reference run's states; z is the surface
    integral that makes s = 0 at x (the symbolic ``init``) plus a uniform offset of up to
    max(1.5 times the run's max |s|, 1e-3 max |z|), so the switching function is exercised on
    both sides and s is not below the resolution of z.
    """
    ct = closed_loop(design).controller
    p = ct.params.values
    rng = np.random.default_rng(seed)
    box = 1.5 * np.max(np.abs(ref.states), axis=1) + 1e-6
    X = rng.uniform(-1, 1, (4, n)) * box[:, None]
    X = X.astype(compiled.dtype).astype(float)  # the C sees exactly these numbers
    Z = np.array(ct.function("init").map(n)(X, p)).ravel()
    s_scale = max(1.5 * float(np.max(np.abs(ref.s))), 1e-3 * float(np.max(np.abs(Z))), 1e-3)
    Z = Z + rng.uniform(-1, 1, n) * s_scale
    Z = Z.astype(compiled.dtype).astype(float)
    sym = np.array(ca.vertcat(*ct.function("step").map(n)(X, Z[None, :], p)))
    c = compiled
    out = np.zeros((5, n))
    xr, u = (c.real * 4)(), c.real(0.0)
    for i in range(n):
        st = c.State(z=Z[i], ready=1)
        xr[:] = X[:, i].tolist()
        if c.step_fn(ctypes.byref(st), xr, ctypes.byref(u)) != 0:
            out[:, i] = math.nan
            continue
        out[:, i] = [u.value, st.z, st.s, st.u0, st.u1]
    names = ("u", "z_next", "s", "u0", "u1")
    errs = {}
    for k, nm in enumerate(names):
        scale = max(float(np.max(np.abs(sym[k]))), np.finfo(float).tiny)
        d = np.abs(out[k] - sym[k])
        errs[nm] = math.inf if not np.all(np.isfinite(d)) else float(np.max(d) / scale)
    return errs


def sil_check(
    design: Design,
    out_dir: str | Path | None = None,
    real: str = "double",
    ts: float | None = None,
    integration: str | None = None,
) -> SilReport:
    """Export (unless ``out_dir`` already holds this export), compile, and check the C in the loop.

    Returns a `SilReport`; ``passed`` is False when any tolerance is exceeded.
    """
    d = export_design(design, ts, integration)
    with tempfile.TemporaryDirectory() as tmp:
        exp = export(d, out_dir if out_dir is not None else tmp, real=real)
        compiled = CompiledExport(exp)
    scenario = "design"
    if real == "float":
        dc = d.replace(SMOOTH)
        if not np.array_equal(closed_loop(dc).controller.params.values, closed_loop(d).controller.params.values):
            raise HgdctlError(f"{d.source}: the smooth check scenario changes the controller; cannot check float")
        d, scenario = dc, "smooth: " + ", ".join(f"{k}={v!r}" for k, v in SMOOTH.items())
    py = closed_loop(d).run(warn=False)
    res_c, samples = run_c(d, compiled)
    rel_u = _rel(res_c.u, py.u)
    rel_x = _rel(res_c.states, py.states)
    rnd = random_step_check(d, compiled, py)
    mc, mp = metrics(res_c), metrics(py)
    mrel, floor = {}, []
    for k in KEYS:
        a, b = getattr(mc, k), getattr(mp, k)
        mrel[k] = 0.0 if a == b else abs(a - b) / max(abs(b), np.finfo(float).tiny)
        if mrel[k] > METRIC_RTOL_FLOAT and abs(a - b) <= METRIC_FLOOR_FLOAT * _metric_scale(k, d, b):
            floor.append(k)  # below float resolution of the metric: counts as equal
    if real == "double":
        tol_sil, tol_rnd, tol_m = SIL_TOL_DOUBLE, RANDOM_TOL_DOUBLE, 0.0
        ok_m = True
    else:
        tol_sil, tol_rnd, tol_m = SIL_TOL_FLOAT, RANDOM_TOL_FLOAT, METRIC_RTOL_FLOAT
        ok_m = all(v <= tol_m or k in floor for k, v in mrel.items())
    passed = (
        res_c.status == "ok"
        and py.status == "ok"
        and rel_u <= tol_sil
        and rel_x <= tol_sil
        and max(rnd.values()) <= tol_rnd
        and ok_m
    )
    return SilReport(
        d.name,
        real,
        rel_u,
        rel_x,
        rnd,
        mc,
        mp,
        mrel,
        tol_sil,
        tol_rnd,
        tol_m,
        passed,
        samples,
        res_c.status,
        scenario,
        tuple(floor),
        res_c,
    )


def _metric_scale(key: str, design: Design, value: float) -> float:
    """Resolution scale of a metric: |e(0)| for error metrics, the horizon for times, 0 otherwise."""
    if key in ("steady_state_error", "max_overshoot"):
        return abs(float(closed_loop(design).plant.error(np.array(design.simulation.x0))))
    if key == "settling_time":
        return design.simulation.horizon
    return 0.0  # sums and peaks: no floor, 3 significant digits required


# -- command line -------------------------------------------------------------------------
def register(sub: argparse._SubParsersAction) -> None:
    """Add ``export``."""
    from hgdctl.app.cli import add_design_arguments

    p = sub.add_parser(
        "export",
        help="write the controller step as C (and check it in the loop)",
        description=(
            "Write DIR/<name>.h, <name>.c, <name>.json and <name>_main.c: the sampled-data controller step of "
            "DESIGN as C99, generated by CasADi from the simulator's own expression. With --check, compile it and "
            "run it in closed loop with the nonlinear plant against the Python sampled-data simulation."
        ),
    )
    add_design_arguments(p)
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--real", choices=REALS, default="double", help="C floating-point type (default: %(default)s)")
    p.add_argument("--ts", type=float, metavar="SECONDS", help="sampling period, overrides simulation.ts")
    p.add_argument("--integration", choices=INTEGRATIONS, help="surface-integral update, overrides the design's")
    p.add_argument("--check", action="store_true", help="run the software-in-the-loop check (exit 1 if it fails)")
    p.set_defaults(handler=run_export)


def run_export(args: argparse.Namespace) -> int:
    """Handle ``hgdctl export``."""
    from hgdctl.config.design import load_design

    design = export_design(load_design(args.design, args.overrides), args.ts, args.integration)
    res = export(design, args.out, real=args.real)
    for path in res.files.values():
        print(f"wrote {path}")
    print(f"{res.name}: {res.real}, Ts = {res.ts:g} s, integration {res.integration}, sha256 {res.hash}")
    if not args.check:
        return 0
    report = sil_check(design, args.out, real=args.real)
    print(report.summary())
    return 0 if report.passed else 1


def register_bench(bench_sub: argparse._SubParsersAction) -> None:
    """Add ``bench export`` (called by ``hgdctl bench``)."""
    from hgdctl.app.cli import add_design_arguments

    p = bench_sub.add_parser(
        "export",
        help="ns per exported step call: C loop, hand-written C, Python",
        description=(
            "Time <name>_step in a tight C loop against a hand-written C QISMC law compiled in the same run, and "
            "the same step called from Python (CasADi Function, compiled C through ctypes)."
        ),
    )
    add_design_arguments(p)
    p.add_argument("--ts", type=float, default=None, metavar="SECONDS", help="sampling period (default 1e-5 if unset)")
    p.add_argument("--calls", type=int, default=1_000_000, help="calls per C timing (default: %(default)s)")
    p.set_defaults(handler=run_bench)


def run_bench(args: argparse.Namespace) -> int:
    """Handle ``hgdctl bench export``."""
    from hgdctl.config.design import load_design

    design = load_design(args.design, args.overrides)
    ts = args.ts if args.ts is not None else (design.simulation.ts or 1e-5)
    figures = bench(design, ts=ts, calls=args.calls)
    for key, value in figures.items():
        print(f"{key:<28} {value:.4g}")
    return 0


def bench(design: Design, ts: float = 1e-5, calls: int = 1_000_000) -> dict[str, float]:
    """Return timing figures (ns per call) of the exported step; QISMC designs only."""
    import timeit

    d = export_design(design, ts)
    if d.controller.kind != "qismc":
        raise DesignError(d.source, "controller.kind", "the hand-written reference is QISMC; bench a qismc design")
    ct = closed_loop(d).controller
    p = ct.params
    with tempfile.TemporaryDirectory() as tmp:
        exp = export(d, tmp)
        name = d.name

        def vec(v: np.ndarray) -> str:
            return ", ".join(repr(float(a)) for a in np.asarray(v).reshape(-1, order="F"))

        Bfull = closed_loop(d).plant.B.reshape(-1)
        cs = d.controller
        text = Template(T.BENCH.replace("${name}", name).replace("${NAME}", name.upper())).substitute(
            K=vec(p.value("K")),
            B=vec(Bfull),
            Ad=vec(p.value("Ad")),
            Bd=vec(p.value("Bd")),
            sigma=repr(cs.sigma),
            zeta0=repr(cs.zeta0),
            zeta1=repr(cs.zeta1),
            lambda0=repr(cs.lambda0),
            lambda1=repr(cs.lambda1),
            eta0=repr(cs.eta0),
            eta1=repr(cs.eta1),
            epsilon=repr(cs.epsilon),
            ts=repr(d.simulation.ts),
            x0=", ".join(repr(float(v)) for v in d.simulation.x0),
        )
        if d.controller.switching != "tanh" or d.controller.integration != "exact":
            raise DesignError(d.source, "controller.switching", "the hand-written reference uses tanh and exact")
        Path(tmp, "bench.c").write_text(text)
        _cc([*STRICT_FLAGS, "bench.c", f"{name}.c", "-lm", "-o", "bench"], "bench.c", cwd=Path(tmp))
        proc = subprocess.run([str(Path(tmp, "bench")), str(calls)], capture_output=True, text=True, check=True)
        vals = dict(line.split()[:2] for line in proc.stdout.splitlines())
        compiled = CompiledExport(exp)
    f = ct.function("step")
    x0, z0 = np.array(d.simulation.x0), ct.init(np.array(d.simulation.x0))
    pv = p.values
    n_py = 2000
    t_casadi = min(timeit.repeat(lambda: f(x0, z0, pv), number=n_py, repeat=3)) / n_py
    c = compiled
    st, xr, u = c.State(), (c.real * 4)(*x0), c.real(0.0)
    c.init_fn(ctypes.byref(st), xr)
    t_ctypes = min(timeit.repeat(lambda: c.step_fn(ctypes.byref(st), xr, ctypes.byref(u)), number=n_py, repeat=3))
    gen, hand = float(vals["generated_ns"]), float(vals["hand_ns"])
    return {
        "generated C step (ns)": gen,
        "hand-written C step (ns)": hand,
        "ratio generated/hand": gen / hand,
        "hand vs generated rel diff": float(vals["rel_diff"]),
        "CasADi Function call (ns)": 1e9 * t_casadi,
        "C step via ctypes (ns)": 1e9 * t_ctypes / n_py,
    }
