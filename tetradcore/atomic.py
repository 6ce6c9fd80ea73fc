"""Atomic file writes: a unique temporary name in the target's folder, then a rename.

The temporary name holds the process id and a random token
(``.NAME.<pid>.<token>.tmp``), so two processes writing into one folder at once (two
stages on one flight folder, ``make -j2``) never collide, and a process killed
mid-write leaves at most a hidden temporary file, never a half-written file under the
final name.  This module imports nothing heavy, so the tape layer can use it.
"""

from __future__ import annotations

import os
import secrets
from pathlib import Path


def tmp_path_for(path: str | os.PathLike, suffix: str = "") -> Path:
    """A unique temporary name beside ``path`` (``suffix`` kept last, e.g. ``".png"``
    for writers that infer the format from the name)."""
    path = Path(path)
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp{suffix}")


def atomic_write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (unique temporary name, then :func:`os.replace`)."""
    path = Path(path)
    tmp = tmp_path_for(path)
    try:
        with open(tmp, "wb") as fh:
            fh.write(data)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
