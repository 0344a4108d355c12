"""Argument types for the command line: numbers within bounds, with one-line errors."""

from __future__ import annotations

import argparse
from collections.abc import Callable
import math


def bounded(kind: type[int] | type[float], *, low: float | None = None,
            high: float | None = None, low_open: bool = False, high_open: bool = False,
            what: str = 'a number') -> Callable[[str], float]:
    """An argparse ``type`` that parses ``kind`` and checks it lies within the bounds.

    ``low``/``high`` of None are unbounded; ``*_open`` excludes the bound itself. The error
    names the interval, e.g. ``must lie in (0, 90), got 95``.
    """
    lo_text = '-inf' if low is None else f'{low:g}'
    hi_text = 'inf' if high is None else f'{high:g}'
    interval = f'{"(" if low_open or low is None else "["}{lo_text}, {hi_text}' \
               f'{")" if high_open or high is None else "]"}'

    def parse(text: str) -> float:
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'expected {what}, got {text!r}') from None
        ok = math.isfinite(value)
        if ok and low is not None:
            ok = value > low if low_open else value >= low
        if ok and high is not None:
            ok = value < high if high_open else value <= high
        if not ok:
            raise argparse.ArgumentTypeError(f'must lie in {interval}, got {text}')
        return value

    return parse
