"""``hgdctl designs``: the shipped designs, and a copy of one to edit."""

from __future__ import annotations

import argparse
from pathlib import Path

from hgdctl.core.errors import HgdctlError


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``designs`` with its ``copy`` subcommand."""
    p = sub.add_parser(
        "designs",
        help="list the shipped designs, or copy one to edit",
        description=(
            "List the design files shipped with hgdctl, each with its one-line description. Every command takes "
            "a shipped design's name (e.g. paper-qismc) where it takes a design file. 'hgdctl designs copy NAME' "
            "writes one into a folder to edit."
        ),
    )
    p.set_defaults(handler=run_list)
    dsub = p.add_subparsers(dest="designs_command", metavar="ACTION")
    c = dsub.add_parser(
        "copy",
        help="write a shipped design into a folder, to edit",
        description="Write the shipped design NAME as DIR/NAME.toml (DIR default: the current folder).",
    )
    c.add_argument("name", metavar="NAME", help="a shipped design (see 'hgdctl designs')")
    c.add_argument("dir", nargs="?", default=".", metavar="DIR", help="folder to write into (default: .)")
    c.add_argument("--force", action="store_true", help="overwrite DIR/NAME.toml if it exists")
    c.set_defaults(handler=run_copy)


def run_list(args: argparse.Namespace) -> int:
    """Print every shipped design with its description."""
    from hgdctl.config.shipped import description, folder, shipped

    designs = shipped()
    if not designs:
        raise HgdctlError("designs: no shipped designs found; reinstall hgdctl (python -m pip install hgdctl)")
    width = max(len(name) for name in designs)
    for name, path in designs.items():
        print(f"{name:<{width}}  {description(path)}")
    print(f"\n{len(designs)} designs in {folder()}; 'hgdctl designs copy NAME [DIR]' writes one to edit")
    return 0


def run_copy(args: argparse.Namespace) -> int:
    """Copy one shipped design into DIR."""
    from hgdctl.config.shipped import names, shipped
    from hgdctl.core.output import atomic_write, declare

    designs = shipped()
    name = args.name[: -len(".toml")] if args.name.endswith(".toml") else args.name
    if name not in designs:
        raise HgdctlError(f"designs copy: {args.name}: not a shipped design; use one of {', '.join(names())}")
    target = Path(args.dir) / f"{name}.toml"
    if target.exists() and not args.force:
        raise HgdctlError(f"designs copy: {target}: exists; edit it, choose another DIR, or pass --force to replace it")
    declare(args.dir, "DIR", folder=True)
    atomic_write(target, designs[name].read_bytes())
    print(f"wrote {target} (edit it, then e.g. 'hgdctl simulate {target}')")
    return 0
