"""argparse ``type=`` callables for the command-line tools: finite numbers in a range.

``ap.add_argument("--fps", type=number(gt=0.0))`` refuses ``--fps 0``, ``--fps nan`` and
``--fps abc`` with argparse's own one-line error naming the option, the value given and
what is allowed (exit 2), before the tool does any work.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable


def number(kind: type = float, *, gt: float | None = None, ge: float | None = None,
           le: float | None = None) -> Callable[[str], float]:
    """A parser of ``kind`` (``float`` or ``int``) that is finite, ``> gt``, ``>= ge`` and
    ``<= le`` (each when given)."""
    allowed = " and ".join([*([f"> {gt:g}"] if gt is not None else []),
                            *([f">= {ge:g}"] if ge is not None else []),
                            *([f"<= {le:g}"] if le is not None else [])])
    what = "an integer" if kind is int else "a finite number"
    want = what + (f" {allowed}" if allowed else "")

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not {what}") from None
        if not math.isfinite(value) or (gt is not None and not value > gt) or (
                ge is not None and not value >= ge) or (le is not None and not value <= le):
            raise argparse.ArgumentTypeError(f"{text} is invalid: expected {want}")
        return value

    return parse
