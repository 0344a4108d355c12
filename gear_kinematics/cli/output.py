"""Files the commands write: whole or not at all."""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import os
from pathlib import Path
import tempfile
from typing import TextIO

from gear_kinematics.errors import UsageError


@contextlib.contextmanager
def atomic_text_file(path: Path) -> Iterator[TextIO]:
    """A text stream onto a temporary file that becomes ``path`` when the block ends well.

    Whatever stops the writing (an error, Ctrl-C) leaves no file, torn or whole, at ``path``.
    """
    directory = path.parent if str(path.parent) else Path('.')
    try:
        fd, tmp = tempfile.mkstemp(dir=directory, prefix=f'.{path.name}.', suffix='.tmp')
    except OSError as exc:
        raise UsageError(f'cannot write {path}: {exc.strerror}') from None
    try:
        with os.fdopen(fd, 'w', encoding='utf-8', newline='') as stream:
            yield stream
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise UsageError(f'cannot write {path}: {exc.strerror}') from None
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
