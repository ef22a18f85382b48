"""Numbers in printed tables: no ``-0.0000`` (issue 17).

A value that rounds to zero at the printed precision (-3e-7 at ``.4f``) keeps its minus sign in
Python's formatting; :func:`fnum` prints it as zero, and :func:`fvec` does so for a vector.
"""
from __future__ import annotations

import numpy as np


def fnum(x, spec: str = ".4f") -> str:
    """``format(x, spec)``, but a number printed as zero carries no minus sign."""
    text = format(x, spec)
    if "-" in text:
        try:
            if float(text.strip()) == 0.0:
                return format(0.0, spec)
        except ValueError:  # not a plain number (e.g. '%' or a padded complex): as formatted
            pass
    return text


def fvec(v, digits: int = 4) -> str:
    """``[a, b, c]`` at ``digits`` decimals, without ``-0.0000``."""
    return "[" + ", ".join(fnum(x, f".{digits}f") for x in np.asarray(v, float).reshape(-1)) + "]"
