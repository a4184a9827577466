"""The rule for names that prefix exported C symbols and files (one rule for the design file and the exporter)."""

from __future__ import annotations

import re

#: Longest name: C99 guarantees 63 significant characters of an internal identifier.
MAX_NAME = 63
_NAME = re.compile(r"[A-Za-z][A-Za-z0-9]*(_[A-Za-z0-9]+)*")


def name_problem(name: str) -> str | None:
    """Return what is wrong with ``name`` as a C prefix (with the fix), or None when it is usable.

    Letters and digits, starting with a letter, joined by single underscores: a leading
    underscore is reserved in C, a trailing or double one collides with the generated
    ``<name>_<function>`` symbols, and the generated names add up to 9 characters to it.
    """
    if len(name) > MAX_NAME:
        return f"{name[:20]!r}... has {len(name)} characters; use at most {MAX_NAME} (e.g. 'paper_qismc')"
    if not _NAME.fullmatch(name):
        return (
            f"{name!r} cannot prefix C symbols; use letters and digits starting with a letter, joined by single "
            "underscores (no leading, trailing or double _), e.g. 'paper_qismc'"
        )
    return None
