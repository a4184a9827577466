"""Writing output files so that a failure never leaves a half-written file."""

from __future__ import annotations

import json
import math
import os
import tempfile
from pathlib import Path
from typing import Any


def atomic_write(path: str | Path, text: str | bytes) -> None:
    """Write ``text`` to ``path`` through a temporary file and an atomic rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "wb") as fh:
            fh.write(text.encode() if isinstance(text, str) else text)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the usual file mode
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def jsonable(v: Any) -> Any:
    """Return ``v`` with non-finite floats as the strings ``"inf"``, ``"-inf"``, ``"nan"``.

    Strict JSON has no infinities; a settling time beyond the horizon is ``"inf"``.
    """
    if isinstance(v, dict):
        return {k: jsonable(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [jsonable(x) for x in v]
    if isinstance(v, float) and not math.isfinite(v):
        return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    return v


def json_text(v: Any, indent: int | None = 2) -> str:
    """Return strict JSON text of ``v`` (non-finite floats as strings, see `jsonable`)."""
    return json.dumps(jsonable(v), indent=indent, allow_nan=False) + "\n"
