"""``hgdctl bench``: speed measured as ratios against baselines run in the same process.

``bench sim`` times the paper's QISMC closed loop (0.2 s at dt = 1e-6 by default:
200 000 RK4 steps) three ways: hgdctl's compiled run, `control.input_output_response`
(RK45 at rtol 1e-8, the same CasADi right-hand side) and a plain hand-written C loop of
the same RK4 and model (``templates/handwritten_loop.c.in``). ``bench export`` times the
exported step against a hand-written C QISMC law (``templates/bench_export.c.in``);
``bench montecarlo`` the campaign throughput against the hand-written loop on the same cores.
The hand-written baselines live here, with the benchmarks, and nowhere else. The options and
``bench cli`` (process start of ``hgdctl --help``) are in `hgdctl.app.cmd_bench`.
"""

from __future__ import annotations

import argparse
import ctypes
import subprocess
import tempfile
import time
from pathlib import Path
from string import Template
from typing import Any

import numpy as np

from hgdctl.core.cbuild import build_library
from hgdctl.core.templates import template

_DBL = ctypes.POINTER(ctypes.c_double)
#: Trajectories are compared at this time (s), before chaotic divergence sets in.
CHECK_TIME = 1e-3


def handwritten_library() -> ctypes.CDLL:
    """Return the compiled hand-written C closed loop (``hw_run(w0, prm, n, h, out)``)."""
    lib = build_library(template("hgdctl.app", "handwritten_loop.c.in").template, "hgdhand")
    lib.hw_run.restype = ctypes.c_int
    lib.hw_run.argtypes = [_DBL, _DBL, ctypes.c_long, ctypes.c_double, _DBL]
    return lib


def handwritten_parameters(cl) -> np.ndarray:  # noqa: ANN001 - ClosedLoop
    """The hand-written loop's prm vector for a QISMC `ClosedLoop` built on the paper's model."""
    pl, ct = cl.plant.params, cl.controller.params
    return np.r_[
        pl.value("uncertainty_scale").ravel(),
        pl.value("uncertainty_b_scale").ravel(),
        pl.value("friction_scale").ravel(),
        pl.value("backlash_width").ravel(),
        ct.value("K").ravel(),
        ct.value("lambda0").ravel(),
        ct.value("eta0").ravel(),
        ct.value("eta1").ravel(),
        ct.value("epsilon").ravel(),
        ct.value("sigma").ravel(),
    ].astype(float)


def _best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return min(times)


def bench_sim(args: argparse.Namespace) -> int:
    """Time the paper's QISMC loop: hgdctl's compiled run, a hand-written C loop, input_output_response."""
    import control

    from hgdctl.app.reproduce import paper_design
    from hgdctl.config.build import closed_loop

    horizon, dt = args.horizon, args.dt
    design = paper_design("qismc").replace({"simulation.horizon": horizon}, source="--horizon")
    design = design.replace({"simulation.dt": dt}, source="--dt")
    cl = closed_loop(design)
    x0 = np.array(design.simulation.x0)
    t = time.perf_counter()
    cl.run(warn=False)
    print(f"first call (generate + compile or load from cache): {time.perf_counter() - t:.3f} s")
    ours = _best(lambda: cl.run(warn=False), args.repeat)
    r = cl.run(warn=False)
    hw = handwritten_library()
    prm = handwritten_parameters(cl)
    w0 = np.r_[x0, cl.controller.init(x0), 0.0, 0.0]
    n = round(horizon / dt)
    out = np.zeros(7)
    hand = _best(
        lambda: hw.hw_run(w0.ctypes.data_as(_DBL), prm.ctypes.data_as(_DBL), n, dt, out.ctypes.data_as(_DBL)),
        args.repeat,
    )
    # The QISMC loop is chaotic after about 1 ms (README, Simulation): compare the trajectories before that.
    k_cmp = int(np.searchsorted(r.time, CHECK_TIME))
    hw.hw_run(
        w0.ctypes.data_as(_DBL), prm.ctypes.data_as(_DBL), round(r.time[k_cmp] / dt), dt, out.ctypes.data_as(_DBL)
    )
    scale = np.maximum(np.abs(r.states).max(axis=1), 1e-300)
    diff = np.max(np.abs(out[:4] - r.states[:, k_cmp]) / scale)
    print(f"hgdctl compiled run       : {ours * 1e3:8.2f} ms  ({n} RK4 steps, dt = {dt:g} s)")
    print(
        f"hand-written C RK4 loop   : {hand * 1e3:8.2f} ms  (same model; state difference at t = "
        f"{r.time[k_cmp]:g} s: {diff:.1e})"
    )
    print(f"ratio hgdctl / hand C     : {ours / hand:8.2f}   (target <= 2)")
    if args.skip_baseline:
        return 0
    p = np.r_[cl.parameters, 0.0]
    rhs = cl.rhs

    def upd(_t, w, _u, _params):
        return np.array(rhs(w, p)).ravel()

    sys = control.nlsys(upd, None, states=7, inputs=0, outputs=7, name="qismc_loop")
    t_eval = r.time
    print(f"control.input_output_response (RK45, rtol {args.rtol:g}) on the same right-hand side ...", flush=True)
    t = time.perf_counter()
    resp = control.input_output_response(
        sys, t_eval, 0, w0, solve_ivp_method="RK45", solve_ivp_kwargs={"rtol": args.rtol, "atol": 1e-10}
    )
    base = time.perf_counter() - t
    xb = np.asarray(resp.states)[:4, k_cmp]
    err = np.max(np.abs(xb - r.states[:, k_cmp]) / scale)
    print(
        f"input_output_response     : {base * 1e3:8.1f} ms  (state difference to hgdctl at t = "
        f"{r.time[k_cmp]:g} s: {err:.1e})"
    )
    print(f"speed-up over it          : {base / ours:8.0f}x  (target >= 300)")
    return 0


def bench_export(args: argparse.Namespace) -> int:
    """ns per exported step call: the generated C in a tight loop, a hand-written C law, and Python."""
    from hgdctl.config.design import load_design

    design = load_design(args.design, args.overrides)
    ts = args.ts if args.ts is not None else (design.simulation.ts or 1e-5)
    figures = bench_export_figures(design, ts=ts, calls=args.calls)
    for key, value in figures.items():
        print(f"{key:<28} {value:.4g}")
    return 0


def bench_export_figures(design: Any, ts: float = 1e-5, calls: int = 1_000_000) -> dict[str, float]:
    """Return timing figures (ns per call) of the exported step; QISMC designs only."""
    import timeit

    from hgdctl.codegen.export import STRICT_FLAGS, CompiledExport, cc
    from hgdctl.config.build import closed_loop
    from hgdctl.config.exporting import export_design, export_files
    from hgdctl.core.errors import DesignError

    d = export_design(design, ts)
    if d.controller.kind != "qismc":
        raise DesignError(d.source, "controller.kind", "the hand-written reference is QISMC; bench a qismc design")
    ct = closed_loop(d).controller
    p = ct.params
    with tempfile.TemporaryDirectory() as tmp:
        exp = export_files(d, tmp, surface_form="z")  # the hand-written reference is the z form
        name = d.name

        def vec(v: np.ndarray) -> str:
            return ", ".join(repr(float(a)) for a in np.asarray(v).reshape(-1, order="F"))

        Bfull = closed_loop(d).plant.B.reshape(-1)
        cs = d.controller
        text = Template(
            template("hgdctl.app", "bench_export.c.in")
            .template.replace("${name}", name)
            .replace("${NAME}", name.upper())
        ).substitute(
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
        cc([*STRICT_FLAGS, "bench.c", f"{name}.c", "-lm", "-o", "bench"], "bench.c", cwd=Path(tmp))
        proc = subprocess.run([str(Path(tmp, "bench")), str(calls)], capture_output=True, text=True, check=True)
        vals = dict(line.split()[:2] for line in proc.stdout.splitlines())
        compiled = CompiledExport(exp)
    f = ct.step_function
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


def bench_montecarlo(args: argparse.Namespace) -> int:
    """Simulations per second of the paper's QISMC campaign (0.2 s, dt = 1e-6) on W cores, against a
    hand-written C RK4 loop of the same model on the same cores, and the per-run cost through Dask."""
    from concurrent.futures import ThreadPoolExecutor

    from hgdctl.app.reproduce import paper_design
    from hgdctl.campaigns.runner import Sample, draw, loop_of, open_folder, run_local
    from hgdctl.campaigns.store import export, read_runs
    from hgdctl.config.campaigning import campaign_of

    design = paper_design("qismc").replace({"simulation.horizon": args.horizon}, source="--horizon")
    design = design.replace({"simulation.dt": args.dt}, source="--dt")
    setup = campaign_of(design)
    cl = loop_of(setup)
    cl.run(warn=False)  # generate + compile, or load from the cache
    samples = [draw(setup, 0, i) for i in range(args.n)]
    n_steps = round(args.horizon / args.dt)
    print(
        f"{design.name}: {args.n} runs of {args.horizon:g} s at dt = {args.dt:g} s ({n_steps} RK4 steps each), "
        f"{args.workers} workers"
    )

    # Hand-written C: the same drawn plants, one ctypes call per run (the GIL is released), W threads.
    hw = handwritten_library()
    base = handwritten_parameters(cl)
    friction = float(np.ravel(cl.plant.params.value("friction_scale"))[0])

    def hand(s: Sample) -> None:
        prm = base.copy()
        prm[:4] = (s.uncertainty_scale, s.uncertainty_b_scale, friction * s.friction_scale, s.backlash_width)
        x0 = np.array(s.x0)
        w0 = np.r_[x0, cl.controller.init(x0), 0.0, 0.0]
        out = np.zeros(7)
        hw.hw_run(w0.ctypes.data_as(_DBL), prm.ctypes.data_as(_DBL), n_steps, args.dt, out.ctypes.data_as(_DBL))

    hand(samples[0])
    t = time.perf_counter()
    with ThreadPoolExecutor(args.workers) as pool:
        list(pool.map(hand, samples))
    t_hand = time.perf_counter() - t

    # hgdctl: the campaign's own local backend (draw, run, metrics, SQLite commit per run).
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "local"
        identity = {"digest": setup.digest, "seed": "0", "n": str(args.n), "design": design.name}
        db = open_folder(out, identity, resume=False)
        t = time.perf_counter()
        run_local(setup, 0, list(range(args.n)), args.workers, None, db, None)
        t_ours = time.perf_counter() - t
        db.close()
        t = time.perf_counter()
        export(out, setup, 0)
        t_export = time.perf_counter() - t
        local_rows = read_runs(out)
    rate_hand, rate_ours = args.n / t_hand, args.n / t_ours
    print(f"hand-written C RK4 loop  : {rate_hand:7.2f} simulations/s  ({t_hand:.2f} s; final state only)")
    print(f"hgdctl montecarlo, local : {rate_ours:7.2f} simulations/s  ({t_ours:.2f} s; logs, metrics, SQLite)")
    print(f"throughput ratio         : {rate_ours / rate_hand:7.1%}  (target >= 75 %)")
    print(f"exports (csv, json, md, png) once per campaign: {t_export:.2f} s")
    if args.no_dask:
        return 0
    return _bench_dask(args, setup, local_rows, t_ours)


def _bench_dask(args: argparse.Namespace, setup: Any, local_rows: list[dict], t_local: float) -> int:
    from hgdctl.campaigns.runner import SCHEDULER_TIMEOUT, connect_scheduler, open_folder, run_dask
    from hgdctl.campaigns.store import read_runs

    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        print("Dask not installed: python -m pip install 'hgdctl[cluster]'")
        return 0
    cluster = None
    if args.scheduler:
        client = connect_scheduler(args.scheduler, SCHEDULER_TIMEOUT)
    else:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=":0")
        client = Client(cluster, set_as_default=False)
    try:
        nworkers = len(client.scheduler_info()["workers"])
        client.run(_warm, setup)  # every worker builds / loads the compiled loop first
        t = time.perf_counter()
        client.gather(client.submit(_noop, -1, pure=False))
        t = time.perf_counter()
        noop = client.gather([client.submit(_noop, i, pure=False) for i in range(200)])
        per_task = (time.perf_counter() - t) / len(noop)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "dask"
            identity = {"digest": setup.digest, "seed": "0", "n": str(args.n), "design": setup.name}
            db = open_folder(out, identity, resume=False)
            t = time.perf_counter()
            run_dask(client, setup, 0, list(range(args.n)), None, db, None)
            t_dask = time.perf_counter() - t
            db.close()
            same = read_runs(out) == local_rows
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    size = max(1, min(64, args.n // (4 * nworkers)))
    print(
        f"Dask ({nworkers} workers, {size} runs per task): {args.n / t_dask:7.2f} simulations/s, "
        f"{t_dask / args.n * 1e3:.1f} ms per run vs {t_local / args.n * 1e3:.1f} ms local; "
        f"results identical to local: {same}"
    )
    print(
        f"Dask scheduling overhead : {per_task * 1e3:.2f} ms per task round trip (200 no-op tasks), "
        f"{per_task / size * 1e3:.2f} ms per run at {size} runs per task"
    )
    return 0


def _noop(i: int) -> int:
    return i


def _warm(setup: Any) -> None:
    from hgdctl.campaigns.runner import loop_of

    loop_of(setup)
