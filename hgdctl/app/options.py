"""Command-line options shared by the commands."""

from __future__ import annotations

import argparse

#: Controller period used by the report's export section when the design is continuous-time (s).
DEFAULT_EXPORT_TS = 1e-5


def add_design_arguments(p: argparse.ArgumentParser, many: bool = False) -> None:
    """Add DESIGN (one or many) and the repeatable --set option."""
    p.add_argument("design", nargs="+" if many else None, metavar="DESIGN", help="design file (TOML), see designs/")
    p.add_argument(
        "--set",
        dest="overrides",
        action="append",
        default=[],
        metavar="SECTION.KEY=VALUE",
        help="override a design key, VALUE a TOML literal (repeatable), e.g. --set controller.epsilon=0.5",
    )
