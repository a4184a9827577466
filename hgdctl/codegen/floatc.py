"""True single precision: rewrite exported C so that a float export computes in float only.

CasADi's code generator takes ``casadi_real = float`` but still writes double literals
(``5.0000000000000000e-01``) and calls the double math functions (``sqrt``, ``tanh``,
``fabs``): every such operation promotes to double, which on a single-precision FPU
(Cortex-M4F) means soft-double library calls and float/double conversions (it has no
option for float math). `to_float` rewrites a C text token by token, leaving comments,
strings and character constants alone:

- a floating literal without suffix becomes the float it was rounded to anyway when
  assigned to a float (the shortest decimal that reads back to that float, suffix ``f``);
- a call of a <math.h> function becomes the call of its float version (``sqrtf``, ``tanhf``...).

The result compiles without a diagnostic under `FLOAT_FLAGS` added to the strict flags.
"""

from __future__ import annotations

import math
import re

import numpy as np

from hgdctl.core.errors import HgdctlError

#: Added to the strict flags for a float export: any implicit promotion to double, or
#: float conversion that changes a value, is an error.
FLOAT_FLAGS = ("-Wdouble-promotion", "-Wfloat-conversion")

#: <math.h> functions (C99) whose float version is the name with suffix ``f``.
MATH_FUNCTIONS = frozenset(
    "acos acosh asin asinh atan atan2 atanh cbrt ceil copysign cos cosh erf erfc exp exp2 expm1 fabs fdim "
    "floor fma fmax fmin fmod hypot log log10 log1p log2 pow round sin sinh sqrt tan tanh trunc".split()
)

_TOKEN = re.compile(
    r"""(?P<skip>/\*.*?\*/|//[^\n]*|"(?:\\.|[^"\\\n])*"|'(?:\\.|[^'\\\n])*')"""
    r"""|(?P<number>\.?\d(?:[eEpP][+-]|[\w.])*)"""
    r"""|(?P<ident>[A-Za-z_]\w*)""",
    re.DOTALL,
)
_CALL = re.compile(r"\s*\(")


def strict_flags(real: str) -> tuple[str, ...]:
    """Return the warnings added to the strict flags for a ``real`` export (`FLOAT_FLAGS` for float)."""
    return FLOAT_FLAGS if real == "float" else ()


def float_literal(text: str) -> str:
    """Return the float literal for one C floating literal without suffix (``text`` unchanged otherwise)."""
    low = text.lower()
    if low.startswith("0x") or not ("." in low or "e" in low) or low[-1] in "fl":
        return text  # integer, hexadecimal, or already suffixed
    value = float(text)
    with np.errstate(over="ignore", under="ignore"):
        single = np.float32(value)
    if math.isinf(single) and not math.isinf(value):
        raise HgdctlError(f"the constant {text} does not fit in a float (|v| > 3.4e38): export it in double")
    out = str(single)
    if "." not in out and "e" not in out:
        out += ".0"
    return out + "f"


def to_float(text: str) -> str:
    """Return C text with every double literal and double math call rewritten in float (see the module)."""

    def sub(m: re.Match[str]) -> str:
        if m.group("number"):
            return float_literal(m.group("number"))
        ident = m.group("ident")
        if ident in MATH_FUNCTIONS and _CALL.match(text, m.end()):
            return ident + "f"
        return m.group(0)  # comments, strings, other identifiers (digits inside them are no numbers)

    return _TOKEN.sub(sub, text)


def float_texts(texts: dict[str, str]) -> dict[str, str]:
    """Apply `to_float` to the C files of an export ({suffix: text}); other files are unchanged."""
    return {k: to_float(v) if k.endswith((".c", ".h")) else v for k, v in texts.items()}
