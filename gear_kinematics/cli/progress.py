"""The progress bar of long commands: one tqdm bar on stderr, on a terminal only.

Every command that runs long shows its progress through :func:`progress`, so they all look
and behave alike::

    from gear_kinematics.cli.progress import progress

    with progress(total=stations, desc='sweep', unit='station', quiet=args.json) as bar:
        for block in blocks:
            ...
            bar.update(len(block))

``progress(total, desc, unit='it', *, quiet=False, stream=None)``
    A context manager giving a :class:`Progress`. ``total`` is the amount of work in
    ``unit`` (``None`` when unknown: a count and a rate, no percentage); ``desc`` names the
    work at the head of the bar. The bar shows the percentage done, the count, the rate and
    the time left; it is drawn on ``stream`` (default :data:`sys.stderr`) and erased when the
    block ends, so what the command prints next starts on a clean line.

    No bar at all, and not a byte written, unless ``stream`` is a terminal and ``quiet`` is
    false: piped or redirected output carries no carriage return, and stdout is never touched.
    Pass ``quiet=args.json`` for a command with ``--json``, and ``quiet=True`` where the
    command's own output goes to the same terminal while the work runs (it would be torn
    by the redraws).

``Progress.update(n=1)``
    Count ``n`` more units done. It is a plain callable of one int, so a model function that
    takes a progress callback (``on_progress: Callable[[int], None]``) can be given
    ``bar.update`` directly; the model itself never imports tqdm.

``is_terminal(stream)``
    Whether a stream is a terminal, the test :func:`progress` makes (False for a pipe, a
    file, a closed stream).

tqdm is imported only when a bar is drawn.
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import sys
from typing import Any, TextIO


class Progress:
    """The handle :func:`progress` gives: :meth:`update` counts work done (a no-op off a tty)."""

    def __init__(self, bar: Any = None) -> None:
        self._bar = bar

    @property
    def shown(self) -> bool:
        """Whether a bar is drawn."""
        return self._bar is not None

    def update(self, n: int = 1) -> None:
        """Count ``n`` more units done."""
        if self._bar is not None:
            self._bar.update(n)


def is_terminal(stream: TextIO) -> bool:
    """Whether ``stream`` is a terminal (False for a pipe, a file or a closed stream)."""
    try:
        return stream.isatty()
    except (AttributeError, ValueError):     # no isatty, or a closed stream
        return False


@contextlib.contextmanager
def progress(total: float | None, desc: str, unit: str = 'it', *, quiet: bool = False,
             stream: TextIO | None = None) -> Iterator[Progress]:
    """A progress bar of ``total`` ``unit`` on a terminal, nothing elsewhere (module docstring).

    Parameters
    ----------
    total : float or None
        The amount of work, in ``unit``; None when unknown (no percentage nor time left).
    desc : str
        What the work is, at the head of the bar.
    unit : str
        The unit of ``total`` and of :meth:`Progress.update` (counts are shown with k, M).
    quiet : bool
        No bar even on a terminal (``--json``, or the command's own output on that terminal).
    stream : text stream, optional
        Where the bar goes (default :data:`sys.stderr`, looked up when called).
    """
    out = sys.stderr if stream is None else stream
    if quiet or not is_terminal(out):
        yield Progress()
        return
    from tqdm import tqdm  # type: ignore[import-untyped]  # tqdm ships no type information
    with tqdm(total=total, desc=desc, unit=unit, unit_scale=True, file=out, leave=False,
              dynamic_ncols=True) as bar:
        yield Progress(bar)
