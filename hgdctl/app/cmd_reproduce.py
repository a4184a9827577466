"""``hgdctl reproduce``: the paper's Tables 2-4 and Figures 6-19."""

from __future__ import annotations

import argparse
from pathlib import Path

from hgdctl.core.errors import HgdctlError


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``reproduce``."""
    p = sub.add_parser(
        "reproduce",
        help="reproduce the paper's Tables 2-4 and Figures 6-19",
        description=(
            "Run SMC, ISMC and QISMC on the paper's two scenarios (without and with Delta A, Delta B), print "
            "Tables 2, 3 and 4 beside the paper's numbers, and write them (Markdown, JSON) with the figures. "
            "Exit 0 when every run is ok, 1 when one diverged, 2 on bad input (nothing written)."
        ),
    )
    p.add_argument("--out", default="reproduce-out", metavar="DIR", help="output folder (default: %(default)s)")
    p.add_argument(
        "--designs", default=None, metavar="DIR", help="folder holding paper-smc/-ismc/-qismc.toml (default: built-in)"
    )
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Run the three controllers on both scenarios and write tables, notes and figures."""
    from hgdctl.app.reproduce import reproduce
    from hgdctl.core.output import declare

    if args.designs is not None and not Path(args.designs).is_dir():
        raise HgdctlError(f"--designs: {args.designs}: no such folder; name the folder of paper-*.toml")
    declare(args.out, "--out", folder=True)
    data = reproduce(Path(args.out), Path(args.designs) if args.designs else None, echo=print)
    return 0 if all(s == "ok" for s in data.get("status", {}).values()) else 1
