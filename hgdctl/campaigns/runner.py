"""Monte Carlo campaigns over the declared uncertainty set, locally or on a Dask cluster.

A campaign draws N plants from ``[montecarlo]`` of a design (Delta A and Delta B scales,
friction level, backlash width, Delta phi amplitude, initial-state spread), runs the
compiled closed loop of the design for each (one compiled library serves every sample:
the drawn values are runtime parameters) and scores it with `hgdctl.sim.metrics`.

Reproducibility: run ``i`` of a campaign with seed ``S`` draws from
``numpy.random.SeedSequence(S, spawn_key=(i,))`` alone, so the results do not depend on
the backend, the number of workers or the batching.

Storage (`hgdctl.campaigns.store`): ``campaign.sqlite`` in the output folder receives every
finished run in its own transaction (a batch of runs at most), so Ctrl-C or a crash loses
no finished run, and ``resume=True`` computes only the missing indices. When every run is
present the folder gets ``runs.csv``, ``summary.json``, ``summary.md`` and ``histograms.png``.
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import sqlite3
import sys
import tempfile
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hgdctl.campaigns.store import (
    DATABASE,
    DRAWN,
    ROW_COLUMNS,
    X0_COLUMNS,
    CampaignError,
    _connect,
    _create,
    _identity,
    export,
    finished,
    read_runs,
    store,
)
from hgdctl.config.design import Design, from_dict, load_design
from hgdctl.core.errors import HgdctlError
from hgdctl.core.output import atomic_write
from hgdctl.model.plant import held_uniform
from hgdctl.sim.metrics import KEYS, UNITS, metrics

#: Default seconds allowed to reach a Dask scheduler.
SCHEDULER_TIMEOUT = 10.0
#: A Dask task should hold about this many seconds of runs (amortises scheduling).
TASK_SECONDS = 0.5


# -- drawing -------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Sample:
    """The plant drawn for run ``index``: scales, widths, initial state and Delta phi sequence."""

    index: int
    uncertainty_scale: float
    uncertainty_b_scale: float
    friction_scale: float
    backlash_width: float
    dphi_amplitude: float
    x0: tuple[float, ...]
    dphi: np.ndarray
    row_scale: tuple[float, ...] = (1.0, 1.0, 1.0, 1.0)


def n_log(design: Design) -> int:
    """Number of log intervals of a run (the length of a Delta phi sequence)."""
    return round(design.simulation.horizon / design.simulation.log_period)


def draw(design: Design, seed: int, index: int) -> Sample:
    """Draw run ``index`` of the campaign ``seed`` from ``design.montecarlo``.

    Every quantity is uniform in its ``[min, max]`` range; x0 is uniform in
    ``simulation.x0 +- x0_spread``; Delta phi is uniform in ``+-dphi_amplitude``, a new value
    every ``plant.dphi_hold`` seconds, sampled per log interval.
    """
    mc, sim = design.montecarlo, design.simulation
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(index,)))
    values = [float(rng.uniform(*getattr(mc, key))) for key in DRAWN]
    spread = np.array(mc.x0_spread)
    x0 = np.array(sim.x0) + rng.uniform(-spread, spread)
    amp = values[-1]
    n = n_log(design)
    dphi = held_uniform(rng, amp, n, design.plant.dphi_hold / sim.log_period)
    rows = (1.0, 1.0, 1.0, 1.0)
    if mc.row_scale:  # drawn last, so the other draws do not depend on it
        rows = tuple(float(rng.uniform(mc.row_scale[2 * i], mc.row_scale[2 * i + 1])) for i in range(4))
    return Sample(index, *values, x0=tuple(float(v) for v in x0), dphi=dphi, row_scale=rows)


# -- running (in any process) --------------------------------------------------------------------
_LOOPS: dict[str, Any] = {}
_LOCK = threading.Lock()


def _loop(data: dict, source: str, digest: str) -> tuple[Design, Any]:
    """Return (design, closed loop) of a campaign, built once per process."""
    from hgdctl.sim.closedloop import closed_loop

    with _LOCK:
        if digest not in _LOOPS:
            design = from_dict(data, source)
            if design.digest() != digest:
                raise CampaignError(
                    f"{source}: the design resolves differently on this host (digest {design.digest()[:12]} != "
                    f"{digest[:12]}); install the same hgdctl version on every worker"
                )
            _LOOPS[digest] = (design, closed_loop(design))
        return _LOOPS[digest]


def run_sample(design: Design, cl: Any, sample: Sample) -> dict[str, Any]:
    """Run one drawn plant through the closed loop; return its row (parameters, status, metrics)."""
    base_friction = float(np.ravel(cl.plant.params.value("friction_scale"))[0])  # 1 with friction, 0 without
    p = cl.parameters_with(
        plant={
            "uncertainty_scale": sample.uncertainty_scale,
            "uncertainty_b_scale": sample.uncertainty_b_scale,
            "friction_scale": base_friction * sample.friction_scale,
            "backlash_width": sample.backlash_width,
            "uncertainty_rows": np.array(sample.row_scale),
        }
    )
    result = cl.run(p=p, x0=np.array(sample.x0), dphi=sample.dphi, warn=False)
    row: dict[str, Any] = {"index": sample.index}
    row.update({key: getattr(sample, key) for key in DRAWN})
    row.update(dict(zip(X0_COLUMNS, sample.x0, strict=True)))
    row.update(dict(zip(ROW_COLUMNS, sample.row_scale, strict=True)))
    row["status"] = result.status
    row["rho_h"] = float(result.rho_h)
    if result.status == "ok":
        m = metrics(result)
        row.update({key: float(getattr(m, key)) for key in KEYS})
    else:
        row.update({key: math.nan for key in KEYS})
    return row


def run_batch(data: dict, source: str, digest: str, seed: int, indices: list[int]) -> list[dict[str, Any]]:
    """Run the campaign's runs ``indices`` (a task of either backend); return their rows."""
    design, cl = _loop(data, source, digest)
    return [run_sample(design, cl, draw(design, seed, i)) for i in indices]


# -- progress --------------------------------------------------------------------------------------
class Progress:
    """A one-line progress bar on stderr (redrawn at most every ``every`` seconds)."""

    def __init__(self, total: int, done: int = 0, stream: Any = None, width: int = 30) -> None:
        self.total, self.done, self.width = total, done, width
        self.stream = sys.stderr if stream is None else stream
        self.start, self.first, self.last = time.perf_counter(), done, 0.0
        tty = getattr(self.stream, "isatty", lambda: False)()
        self.every, self.end = (0.1, "\r") if tty else (2.0, "\n")

    def update(self, k: int) -> None:
        self.done += k
        now = time.perf_counter()
        if now - self.last >= self.every or self.done == self.total:
            self.last = now
            self._draw(now)

    def _draw(self, now: float) -> None:
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * self.width)
        rate = (self.done - self.first) / max(now - self.start, 1e-9)
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        self.stream.write(
            f"montecarlo [{bar:<{self.width}}] {self.done}/{self.total} runs, {rate:.1f} runs/s, "
            f"ETA {eta:.0f} s   {self.end}"
        )
        self.stream.flush()

    def close(self) -> None:
        if self.end == "\r":
            self.stream.write("\n")
            self.stream.flush()


# -- campaign ----------------------------------------------------------------------------------------
def _batches(indices: list[int], size: int) -> list[list[int]]:
    return [indices[i : i + size] for i in range(0, len(indices), size)]


def _open_folder(out: Path, identity: dict[str, str], resume: bool) -> sqlite3.Connection:
    """Open (or create) the campaign database in ``out`` after checking it holds this campaign."""
    path = out / DATABASE
    if path.exists():
        db = _connect(path)
        try:
            held = _identity(db)
        except sqlite3.DatabaseError as exc:
            db.close()
            raise CampaignError(f"{out}: {DATABASE} is not a campaign database ({exc}); choose another --out") from None
        if held != identity:
            db.close()
            diff = [k for k in ("digest", "seed", "n") if held.get(k) != identity[k]]
            what = ", ".join(f"{k} {held.get(k, '?')[:12]} != {identity[k][:12]}" for k in diff) or "its metadata"
            raise CampaignError(f"{out}: holds a different campaign ({what}); choose another --out or delete it")
        if not resume:
            done = len(finished(db))
            db.close()
            raise CampaignError(
                f"{out}: already holds this campaign ({done}/{identity['n']} runs); "
                "pass --resume to continue it or choose another --out"
            )
        return db
    if out.exists() and any(out.iterdir()):
        raise CampaignError(f"{out}: is not empty and holds no campaign; choose an empty or new --out")
    out.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(dir=out, prefix=".campaign-"))
    db = _connect(tmp / DATABASE)
    _create(db, identity)
    db.close()
    for suffix in ("-wal", "-shm"):
        (tmp / (DATABASE + suffix)).unlink(missing_ok=True)
    os.replace(tmp / DATABASE, path)  # the folder holds a complete, empty campaign or nothing
    tmp.rmdir()
    return _connect(path)


def _connect_scheduler(address: str, timeout: float) -> Any:
    try:
        from dask.distributed import Client
    except ImportError:
        raise CampaignError("--scheduler needs Dask: python -m pip install 'hgdctl[cluster]'") from None
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except Exception as exc:  # OSError, TimeoutError, ValueError on a bad address
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise CampaignError(
            f"--scheduler: cannot reach the Dask scheduler at {address} within {timeout:g} s ({msg}); "
            "start one with 'dask scheduler' and pass its tcp://HOST:PORT"
        ) from None


def campaign(
    design: Design,
    n: int,
    seed: int = 0,
    out: str | Path = "montecarlo-out",
    workers: int | None = None,
    scheduler: str | None = None,
    resume: bool = False,
    batch: int | None = None,
    timeout: float = SCHEDULER_TIMEOUT,
    progress: bool = True,
    client: Any = None,
) -> dict[str, Any]:
    """Run (or resume) a Monte Carlo campaign and write its files; return the summary.

    Parameters
    ----------
    design : Design
        The design; its ``[montecarlo]`` table is the uncertainty set.
    n : int
        Number of runs (> 0).
    seed : int
        Campaign seed; run i uses ``SeedSequence(seed, spawn_key=(i,))``.
    out : str or Path
        Output folder (holds ``campaign.sqlite`` and the exports).
    workers : int, optional
        Local worker processes (default: every core); ignored with a scheduler.
    scheduler : str, optional
        Dask scheduler address ``tcp://HOST:PORT``; runs are batched into tasks.
    resume : bool
        Continue the campaign already in ``out``, computing only the missing runs.
    batch : int, optional
        Runs per task (default: sized from the run count and the workers).
    timeout : float
        Seconds allowed to reach the scheduler.
    progress : bool
        Draw a progress bar on stderr.
    client : dask.distributed.Client, optional
        An already connected client (instead of ``scheduler``).
    """
    if isinstance(n, bool) or not isinstance(n, int) or n <= 0:
        raise CampaignError(f"--n: the number of runs must be a positive integer, got {n!r}")
    if not isinstance(seed, int) or seed < 0:
        raise CampaignError(f"--seed: must be a non-negative integer, got {seed!r}")
    if workers is not None and workers <= 0:
        raise CampaignError(f"--workers: must be a positive integer, got {workers!r}")
    if batch is not None and batch <= 0:
        raise CampaignError(f"--batch: must be a positive integer, got {batch!r}")
    sim = design.simulation
    if abs(n_log(design) * sim.log_period - sim.horizon) > 1e-9 * sim.horizon:
        raise CampaignError(
            f"{design.source}: simulation.horizon: {sim.horizon:g} s is not a multiple of "
            f"simulation.log_period = {sim.log_period:g} s"
        )
    out = Path(out)
    identity = {"digest": design.digest(), "seed": str(seed), "n": str(n), "design": design.name}
    own_client = None
    if scheduler is not None and client is None:
        client = own_client = _connect_scheduler(scheduler, timeout)  # before anything is written
    try:
        db = _open_folder(out, identity, resume)
        try:
            atomic_write(out / "design.toml", _design_toml(design))
            todo = [i for i in range(n) if i not in finished(db)]
            bar = Progress(n, n - len(todo)) if progress else None
            try:
                if todo:
                    if client is not None:
                        _run_dask(client, design, seed, todo, batch, db, bar)
                    else:
                        _run_local(design, seed, todo, workers, batch, db, bar)
            except KeyboardInterrupt:
                done = len(finished(db))
                print(
                    f"\nhgdctl: montecarlo: {done}/{n} runs stored in {out / DATABASE}; continue with --resume",
                    file=sys.stderr,
                )
                raise
            finally:
                if bar is not None:
                    bar.close()
            missing = n - len(finished(db))
        finally:
            db.close()
    finally:
        if own_client is not None:
            own_client.close()
    if missing:  # pragma: no cover - every backend path stores or raises
        raise CampaignError(f"{out}: {missing} runs missing after the campaign; run again with --resume")
    return export(out, design, seed)


def _design_toml(design: Design) -> str:
    from hgdctl.config.design import to_toml

    return to_toml(design)


def _store(db: sqlite3.Connection, rows: list[dict[str, Any]], bar: Progress | None) -> None:
    store(db, rows)
    if bar is not None:
        bar.update(len(rows))


def _run_local(
    design: Design,
    seed: int,
    todo: list[int],
    workers: int | None,
    batch: int | None,
    db: sqlite3.Connection,
    bar: Progress | None,
) -> None:
    data, source, digest = design.to_dict(), design.source, design.digest()
    workers = min(workers or os.cpu_count() or 1, len(todo))
    _loop(data, source, digest)  # build (or load) the compiled loop once, before any worker starts
    if workers == 1:
        for i in todo:
            _store(db, run_batch(data, source, digest, seed, [i]), bar)
        return
    size = batch or max(1, min(16, len(todo) // (8 * workers)))
    method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
    pool = ProcessPoolExecutor(
        workers,
        mp_context=multiprocessing.get_context(method),
        initializer=_init_worker,
        initargs=(data, source, digest),
    )
    pending = {pool.submit(run_batch, data, source, digest, seed, b) for b in _batches(todo, size)}
    try:
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                _store(db, f.result(), bar)
    except BaseException:
        for f in pending:
            f.cancel()
        pool.shutdown(wait=True, cancel_futures=True)
        for f in pending:  # batches that finished while shutting down are kept too
            if f.done() and not f.cancelled() and f.exception() is None:
                store(db, f.result())
        raise
    pool.shutdown()


def _init_worker(data: dict, source: str, digest: str) -> None:
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent handles Ctrl-C and keeps what finished
    _loop(data, source, digest)


def _run_dask(
    client: Any,
    design: Design,
    seed: int,
    todo: list[int],
    batch: int | None,
    db: sqlite3.Connection,
    bar: Progress | None,
) -> None:
    from dask.distributed import as_completed

    data, source, digest = design.to_dict(), design.source, design.digest()
    nworkers = max(1, len(client.scheduler_info().get("workers", {})))
    size = batch or max(1, min(64, len(todo) // (4 * nworkers)))
    futures = [
        client.submit(run_batch, data, source, digest, seed, b, pure=False, retries=2) for b in _batches(todo, size)
    ]
    try:
        for f in as_completed(futures, loop=client.loop):
            try:
                rows = f.result()
            except HgdctlError:
                raise
            except Exception as exc:
                raise CampaignError(
                    f"--scheduler: a task failed on the cluster: {type(exc).__name__}: {exc}; "
                    "finished runs are stored, continue with --resume"
                ) from None
            _store(db, rows, bar)
    finally:
        client.cancel([f for f in futures if not f.done()])


# -- command line -------------------------------------------------------------------------------------
def register(sub: argparse._SubParsersAction) -> None:
    """Add ``montecarlo``."""
    from hgdctl.app.cli import add_design_arguments

    p = sub.add_parser(
        "montecarlo",
        help="run a Monte Carlo campaign over the design's uncertainty set",
        description=(
            "Draw N plants from DESIGN's [montecarlo] uncertainty set, run the closed loop for each (locally on "
            "every core, or on a Dask cluster), store every finished run in DIR/campaign.sqlite and write "
            "runs.csv, summary.json, summary.md and histograms.png."
        ),
    )
    add_design_arguments(p)
    p.add_argument("--n", type=int, required=True, metavar="N", help="number of runs")
    p.add_argument("--seed", type=int, default=0, metavar="S", help="campaign seed (default: %(default)s)")
    p.add_argument("--workers", type=int, default=None, metavar="W", help="local worker processes (default: all cores)")
    p.add_argument(
        "--scheduler",
        default=None,
        metavar="ADDRESS",
        help="Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: run locally)",
    )
    p.add_argument("--out", default="montecarlo-out", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--resume", action="store_true", help="continue the campaign in DIR, skipping finished runs")
    p.add_argument("--batch", type=int, default=None, metavar="B", help="runs per task (default: automatic)")
    p.add_argument(
        "--timeout",
        type=float,
        default=SCHEDULER_TIMEOUT,
        metavar="SECONDS",
        help="time allowed to reach the scheduler (default: %(default)s)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(handler=run_montecarlo)


def run_montecarlo(args: argparse.Namespace) -> int:
    """Handle ``hgdctl montecarlo``."""
    if args.n <= 0:  # before the design is even read: nothing to do, nothing written
        raise CampaignError(f"--n: the number of runs must be a positive integer, got {args.n}")
    design = load_design(args.design, args.overrides)
    s = campaign(
        design,
        args.n,
        seed=args.seed,
        out=args.out,
        workers=args.workers,
        scheduler=args.scheduler,
        resume=args.resume,
        batch=args.batch,
        timeout=args.timeout,
        progress=not args.quiet,
    )
    f = s["fractions"]
    print(
        f"{design.name}: {s['runs']} runs, {f['diverged']:.1%} diverged, {f['any']:.1%} beyond the limits "
        f"(max|u| {s['limits']['max_abs_u']:g} V, settling {s['limits']['max_settling_time']:g} s)"
    )
    for key in ("settling_time", "max_abs_u", "int_e2"):
        e = s["statistics"][key]
        print(f"  {key:<14} p5 {e['p5']:.4g}  p50 {e['p50']:.4g}  p95 {e['p95']:.4g}  max {e['max']:.4g} {UNITS[key]}")
    print(f"wrote {Path(args.out) / 'runs.csv'}, summary.json, summary.md, histograms.png")
    return 0


# -- benchmark ----------------------------------------------------------------------------------------
def register_bench(bsub: argparse._SubParsersAction) -> None:
    """Add ``bench montecarlo``."""
    b = bsub.add_parser(
        "montecarlo",
        help="Monte Carlo throughput: local pool vs hand-written C on the same cores, and through Dask",
        description=bench_montecarlo.__doc__,
    )
    b.add_argument("--n", type=int, default=32, help="runs per measurement (default %(default)s)")
    b.add_argument("--workers", type=int, default=2, help="processes / threads on each side (default %(default)s)")
    b.add_argument("--horizon", type=float, default=0.2, help="simulated time (s), default %(default)s")
    b.add_argument("--dt", type=float, default=1e-6, help="RK4 step (s), default %(default)s")
    b.add_argument("--scheduler", default=None, help="Dask scheduler (default: a LocalCluster of --workers processes)")
    b.add_argument("--no-dask", action="store_true", help="skip the Dask measurement")
    b.set_defaults(handler=bench_montecarlo)


def bench_montecarlo(args: argparse.Namespace) -> int:
    """Simulations per second of the paper's QISMC campaign (0.2 s, dt = 1e-6) on W cores, against a
    hand-written C RK4 loop of the same model on the same cores, and the per-run cost through Dask."""
    from concurrent.futures import ThreadPoolExecutor

    from hgdctl.app.bench import _DBL, handwritten_library, handwritten_parameters
    from hgdctl.app.reproduce import paper_design

    if args.n <= 0 or args.workers <= 0:
        raise CampaignError("--n and --workers must be positive integers")
    design = paper_design("qismc").replace([f"simulation.horizon={args.horizon!r}", f"simulation.dt={args.dt!r}"])
    data, source, digest = design.to_dict(), design.source, design.digest()
    _, cl = _loop(data, source, digest)
    cl.run(warn=False)  # generate + compile, or load from the cache
    samples = [draw(design, 0, i) for i in range(args.n)]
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
        identity = {"digest": digest, "seed": "0", "n": str(args.n), "design": design.name}
        db = _open_folder(out, identity, resume=False)
        t = time.perf_counter()
        _run_local(design, 0, list(range(args.n)), args.workers, None, db, None)
        t_ours = time.perf_counter() - t
        db.close()
        t = time.perf_counter()
        export(out, design, 0)
        t_export = time.perf_counter() - t
        local_rows = read_runs(out)
    rate_hand, rate_ours = args.n / t_hand, args.n / t_ours
    print(f"hand-written C RK4 loop  : {rate_hand:7.2f} simulations/s  ({t_hand:.2f} s; final state only)")
    print(f"hgdctl montecarlo, local : {rate_ours:7.2f} simulations/s  ({t_ours:.2f} s; logs, metrics, SQLite)")
    print(f"throughput ratio         : {rate_ours / rate_hand:7.1%}  (target >= 75 %)")
    print(f"exports (csv, json, md, png) once per campaign: {t_export:.2f} s")
    if args.no_dask:
        return 0
    return _bench_dask(args, design, local_rows, t_ours)


def _bench_dask(args: argparse.Namespace, design: Design, local_rows: list[dict], t_local: float) -> int:
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        print("Dask not installed: python -m pip install 'hgdctl[cluster]'")
        return 0
    data, source, digest = design.to_dict(), design.source, design.digest()
    cluster = None
    if args.scheduler:
        client = _connect_scheduler(args.scheduler, SCHEDULER_TIMEOUT)
    else:
        cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True, dashboard_address=":0")
        client = Client(cluster, set_as_default=False)
    try:
        nworkers = len(client.scheduler_info()["workers"])
        client.run(_warm, data, source, digest)  # every worker builds / loads the compiled loop first
        t = time.perf_counter()
        client.gather(client.submit(_noop, -1, pure=False))
        t = time.perf_counter()
        noop = client.gather([client.submit(_noop, i, pure=False) for i in range(200)])
        per_task = (time.perf_counter() - t) / len(noop)
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "dask"
            identity = {"digest": digest, "seed": "0", "n": str(args.n), "design": design.name}
            db = _open_folder(out, identity, resume=False)
            t = time.perf_counter()
            _run_dask(client, design, 0, list(range(args.n)), None, db, None)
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


def _warm(data: dict, source: str, digest: str) -> None:
    _loop(data, source, digest)
