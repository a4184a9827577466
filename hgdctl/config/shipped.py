"""The design files shipped with hgdctl, found by name.

The source of truth is the top-level ``designs/`` folder of the repository; a wheel carries it
as the package data ``hgdctl/designs`` (``pyproject.toml`` maps the folder). Commands take a
shipped design's name (``paper-qismc``) wherever they take a design file; a file of that name
in the working folder wins.
"""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path

#: The repository's folder of design files (a source checkout or an editable install).
SOURCE_FOLDER = Path(__file__).resolve().parents[2] / "designs"


def folder() -> Path | None:
    """The folder of the shipped designs: installed package data, else the source checkout's ``designs/``."""
    try:
        installed = Path(str(resources.files("hgdctl") / "designs"))
    except (ModuleNotFoundError, TypeError):  # pragma: no cover - hgdctl is always importable here
        installed = None
    for candidate in (installed, SOURCE_FOLDER):
        if candidate is not None and candidate.is_dir() and any(candidate.glob("*.toml")):
            return candidate
    return None


def shipped() -> dict[str, Path]:
    """Shipped design name (file stem, e.g. ``paper-qismc``) -> its file, sorted by name."""
    f = folder()
    return {p.stem: p for p in sorted(f.glob("*.toml"))} if f else {}


def names() -> list[str]:
    """The shipped designs' names."""
    return list(shipped())


def description(path: Path) -> str:
    """A design file's one-line ``description`` (empty when it has none or does not parse)."""
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return ""
    text = data.get("description", "")
    return " ".join(text.split()) if isinstance(text, str) else ""


def resolve(path: str | Path) -> Path:
    """The file a design argument names: the path itself if it exists, else the shipped design of that name."""
    p = Path(path)
    if p.exists():
        return p
    key = p.name[: -len(".toml")] if p.name.endswith(".toml") and p.parent == Path() else str(path)
    return shipped().get(key, p)
