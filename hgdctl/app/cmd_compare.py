"""``hgdctl compare``: several designs side by side (metrics table, overlaid e, u, s, pole map)."""

from __future__ import annotations

import argparse

from hgdctl.app.options import add_design_arguments


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``compare``."""
    p = sub.add_parser(
        "compare",
        help="compare designs side by side (metrics table, overlaid e, u, s)",
        description=(
            "Simulate each DESIGN and write one metrics table (compare.md, compare.json) and overlaid plots "
            "of e, u and s (e.png, u.png, s.png) with a pole map (poles.png). Exit 0 when every run is ok, "
            "1 when one diverged, 2 on bad input (nothing written)."
        ),
    )
    add_design_arguments(p, many=True)
    p.add_argument("--out", default="compare-out", metavar="DIR", help="output folder (default: %(default)s)")
    p.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    """Simulate every design, print the table, write the files; exit 0 when every run is ok."""
    from hgdctl.app.explore import compare
    from hgdctl.config.design import load_design
    from hgdctl.core.output import declare

    declare(args.out, "--out", folder=True)
    designs = [load_design(path, args.overrides) for path in args.design]  # validate all before running
    comp = compare(designs)
    print(comp.designs_table())
    print()
    print(comp.table())
    for path in comp.write(args.out):
        print(f"wrote {path}")
    return 0 if all(v.result.status == "ok" for v in comp.items.values()) else 1
