"""How much reading an MCAP file decompresses, from its summary: what a progress bar counts.

:func:`gear_kinematics.bag.reader.read_file` hands a sink one batch per chunk, the chunk's
records decompressed; :func:`decompressed_bytes` is their total, so that the bytes of the
batches seen so far tell how far through the file a reading is.
"""

from __future__ import annotations

from pathlib import Path

from mcap.reader import SeekingReader


def decompressed_bytes(path: Path) -> int | None:
    """The decompressed size of every chunk the summary indexes; None without a summary.

    A torn file (no summary) or a file without chunks gives None: its reading cannot be
    told from its batches alone.
    """
    try:
        with open(path, 'rb') as stream:
            summary = SeekingReader(stream).get_summary()
    except Exception:  # a missing footer or a damaged summary: mcap raises assorted errors
        return None
    if summary is None or not summary.chunk_indexes:
        return None
    return sum(int(index.uncompressed_size) for index in summary.chunk_indexes)
