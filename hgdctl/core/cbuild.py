"""Compile CasADi-generated C into a shared library, cached on disk by content hash.

The cache lives in ``$HGDCTL_CACHE`` (default ``~/.cache/hgdctl``). A library is
built once per distinct source text; later calls, in this process or another, load it.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import subprocess
import tempfile
from pathlib import Path
from typing import Any

import casadi as ca

from hgdctl.core.errors import HgdctlError

#: Flags of the simulation libraries.
CFLAGS = ("-O3", "-fPIC", "-shared", "-std=c99", "-fno-semantic-interposition")


class CompilerError(HgdctlError):
    """No usable C compiler, or the generated code did not compile."""


def compiler() -> str:
    """Return the C compiler to use: ``$CC`` or the first of cc, gcc, clang on PATH."""
    env = os.environ.get("CC")
    candidates = [env] if env else ["cc", "gcc", "clang"]
    for cc in candidates:
        if cc and shutil.which(cc):
            return cc
    raise CompilerError("no C compiler found: install one (Debian: apt-get install gcc) or set CC to its path")


def cache_dir() -> Path:
    """Return the directory of compiled libraries (created; refused with a one-line error when unwritable)."""
    given = os.environ.get("HGDCTL_CACHE")
    path = Path(given) if given else Path.home() / ".cache" / "hgdctl"
    if path in _WRITABLE:
        return path
    what = f"HGDCTL_CACHE: {path}" if given else f"compile cache: {path}"
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise CompilerError(
            f"{what}: cannot write the compile cache ({exc.strerror}); set HGDCTL_CACHE to a writable folder"
        ) from None
    _WRITABLE.add(path)
    return path


_WRITABLE: set[Path] = set()


def generate(functions: list[ca.Function], name: str, real: str = "double", integer: str | None = None) -> str:
    """Return the C source of CasADi functions (one translation unit, no main).

    ``real`` and ``integer`` name the C types CasADi's code uses for ``casadi_real`` and
    ``casadi_int`` (default: double and CasADi's own integer type).
    """
    options: dict[str, Any] = {"with_header": False, "casadi_real": real}
    if integer is not None:
        options["casadi_int"] = integer
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", options)
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        return (Path(tmp) / f"{name}.c").read_text()


_LOADED: dict[str, ctypes.CDLL] = {}


def build_library(source: str, name: str, flags: tuple[str, ...] = CFLAGS) -> ctypes.CDLL:
    """Compile ``source`` (once, cached) and return the loaded library."""
    cc = compiler()
    key = hashlib.sha256((cc + " ".join(flags) + source).encode()).hexdigest()[:20]
    if key in _LOADED:
        return _LOADED[key]
    lib_path = cache_dir() / f"{name}_{key}.so"
    if not lib_path.exists():
        with tempfile.TemporaryDirectory(dir=cache_dir()) as tmp:
            c_path = Path(tmp) / f"{name}.c"
            c_path.write_text(source)
            out = Path(tmp) / "lib.so"
            proc = subprocess.run([cc, *flags, str(c_path), "-o", str(out), "-lm"], capture_output=True, text=True)
            if proc.returncode != 0:
                first = (proc.stderr.strip().splitlines() or ["(no output)"])[0]
                raise CompilerError(f"{cc} failed on generated {name}.c: {first}")
            os.replace(out, lib_path)  # atomic: a concurrent build never sees a half-written file
    lib = ctypes.CDLL(str(lib_path))
    _LOADED[key] = lib
    return lib


def flatten(name: str, f: ca.Function, joint: bool = False) -> ca.Function:
    """Return f as one SX function named ``name`` with common subexpressions merged (faster C).

    By default each output is merged on its own; with ``joint`` across all outputs, so a
    subexpression that several outputs share (the law in a controller's step) is computed once.
    """
    sym = f.sx_in()
    outs = f.call(sym)
    if not joint:
        return ca.Function(name, sym, [ca.cse(o) for o in outs], f.name_in(), f.name_out())
    merged = ca.cse(ca.vertcat(*[ca.vec(o) for o in outs])) if outs else ca.SX(0, 1)
    parts, at = [], 0
    for o in outs:
        parts.append(ca.reshape(merged[at : at + o.numel()], o.size1(), o.size2()))
        at += o.numel()
    return ca.Function(name, sym, parts, f.name_in(), f.name_out())


def work_sizes(functions: list[ca.Function]) -> dict[str, int]:
    """The largest work-array sizes over CasADi functions generated into one C unit (SZ_ARG, SZ_RES, SZ_IW, SZ_W)."""
    return {
        "SZ_ARG": max(f.sz_arg() for f in functions),
        "SZ_RES": max(f.sz_res() for f in functions),
        "SZ_IW": max(f.sz_iw() for f in functions),
        "SZ_W": max(f.sz_w() for f in functions),
    }
