"""Versioned, checksummed ``.npz`` archives (a JSON header plus named arrays).

Used by ``MotionDatabase.save`` and ``IntentionPredictor.save``: no pickle, a format name,
a version, and a SHA-256 checksum over every array, so a corrupt or foreign file gives a
clear ValueError instead of garbage.
"""

from __future__ import annotations

import hashlib
import io
import json
from pathlib import Path

import numpy as np

__all__ = ["write_archive", "read_archive", "checksum"]


def checksum(arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 over names, dtypes, shapes and bytes of the arrays (order-independent)."""
    h = hashlib.sha256()
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(k.encode() + str(a.dtype).encode() + str(a.shape).encode() + a.tobytes())
    return h.hexdigest()


def write_archive(
    path, kind: str, version: int, header: dict, arrays: dict[str, np.ndarray]
) -> Path:
    """Write ``arrays`` and ``header`` (JSON-serialisable) as a compressed ``.npz``."""
    head = dict(header, format=kind, version=version, checksum=checksum(arrays))
    buf = io.BytesIO()
    blob = np.frombuffer(json.dumps(head).encode(), np.uint8)
    np.savez_compressed(buf, __header__=blob, **arrays)
    path = Path(path)
    path.write_bytes(buf.getvalue())
    return path


def read_archive(path, kind: str, version: int) -> tuple[dict, dict[str, np.ndarray]]:
    """Read an archive of ``kind``; ValueError if missing, unreadable, foreign, old or corrupt."""
    path = Path(path)
    what = kind.rsplit(".", 1)[-1]
    if not path.is_file():
        raise ValueError(f"no such {what} file: {path}")
    try:
        with np.load(path, allow_pickle=False) as z:
            header = json.loads(bytes(z["__header__"]).decode())
            arrays = {k: z[k] for k in z.files if k != "__header__"}
    except Exception as e:  # zip, npz and json errors all mean the same to the user
        raise ValueError(f"{path} is not a readable {what} file ({e}).") from None
    if header.get("format") != kind:
        raise ValueError(f"{path} is not a {what} file (format {header.get('format')!r}).")
    if header.get("version") != version:
        raise ValueError(
            f"{path} has {what} format version {header.get('version')}; this iamp-jax reads "
            f"version {version}."
        )
    if checksum(arrays) != header.get("checksum"):
        raise ValueError(f"{path} is corrupt: its checksum does not match its contents.")
    return header, arrays
