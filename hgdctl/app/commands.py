"""Subcommands ``simulate`` and ``reproduce`` (the core pipeline)."""

from __future__ import annotations

import argparse
from pathlib import Path

from hgdctl.config.design import load_design
from hgdctl.core.output import atomic_write, json_text
from hgdctl.sim.closedloop import simulate
from hgdctl.sim.metrics import KEYS, conventions, format_table, metrics


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``simulate`` and ``reproduce``."""
    from hgdctl.app.cli import add_design_arguments

    p = sub.add_parser(
        "simulate",
        help="run one closed loop and print its metrics",
        description="Simulate DESIGN's closed loop (plant + controller) and print the regulation metrics.",
    )
    add_design_arguments(p)
    p.add_argument("--json", metavar="FILE", help="write the metrics (and their conventions) as JSON")
    p.add_argument("--plot", metavar="FILE", help="write e, u and s against time as PNG")
    p.add_argument("--dt", type=float, help="RK4 step (s), overrides simulation.dt")
    p.set_defaults(handler=run_simulate)

    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Tables 2-4 and Figures 6-19",
        description=(
            "Run SMC, ISMC and QISMC on the paper's two scenarios (without and with Delta A, Delta B), print "
            "Tables 2, 3 and 4 beside the paper's numbers, and write them (Markdown, JSON) with the figures."
        ),
    )
    p.add_argument("--out", default="reproduce-out", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument("--designs", default=None, metavar="DIR", help="folder of paper-*.toml (default: built-in)")
    p.set_defaults(handler=run_reproduce)


def run_simulate(args: argparse.Namespace) -> int:
    """Handle ``hgdctl simulate``."""
    design = load_design(args.design, args.overrides)
    result = simulate(design, dt=args.dt)
    m = metrics(result)
    print(f"{design.name}: {result.status}, dt = {result.dt:.3g} s, ts = {result.ts:g} s")
    print(format_table({design.name: m}, log_period=m.log_period))
    if args.json:
        payload = {k: getattr(m, k) for k in KEYS}
        payload.update(
            log_period=m.log_period,
            conventions=conventions(m.log_period),
            status=result.status,
            design=design.name,
            dt=result.dt,
        )
        atomic_write(args.json, json_text(payload))
    if args.plot:
        from hgdctl.app.plotting import plot_run

        plot_run(result, Path(args.plot))
    return 0 if result.status == "ok" else 1


def run_reproduce(args: argparse.Namespace) -> int:
    """Handle ``hgdctl reproduce``."""
    from hgdctl.app.reproduce import reproduce

    reproduce(Path(args.out), Path(args.designs) if args.designs else None, echo=print)
    return 0
