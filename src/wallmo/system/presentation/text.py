"""Values and errors as one line of text: the command line's and the study's tables, error rows."""
from __future__ import annotations

import math
import numbers
from typing import Any


def one_line(text: Any) -> str:
    """``text`` with every run of whitespace (newlines too) made one space."""
    return " ".join(str(text).split())


def error_line(e: BaseException) -> str:
    """An exception as one line: its type, and its message if it has one."""
    text = one_line(e)
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def table_cell(v: Any, markdown: bool = False, digits: int = 4) -> str:
    """A value as a table cell: yes/no for a bool, "never" for an infinite time, ``digits``
    significant digits.  Markdown (docs/results.md): a failed goal in bold, NaN as "-";
    terminal (``wallmo compare``): "NO", and values below 1e-3 in exponent form."""
    if isinstance(v, bool):
        return "yes" if v else "**no**" if markdown else "NO"
    if isinstance(v, numbers.Integral):
        return str(int(v))
    if isinstance(v, float):
        if math.isinf(v):
            return "never"
        if markdown:
            return "-" if math.isnan(v) else f"{v:.{digits}g}"
        return f"{v:.{digits}g}" if abs(v) >= 1e-3 or v == 0 else f"{v:.3e}"
    return str(v)
