"""Atomic, deterministic file writing, and reading a JSON file with one clear error line.

Every artefact is written to a temporary file in the destination folder and renamed into place,
so a killed process never leaves a half-written file under the final name. ``.npz`` archives are
written with fixed zip timestamps so that the same arrays give byte-identical files.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from cadence_bullet.errors import DatasetError

_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (temp file in the same folder, fsync, rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o644)  # mkstemp creates 0600
        os.replace(tmp, path)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        named = named_os_error(e, path)
        if named is e:
            raise
        raise named from e


def named_os_error(e: BaseException, path: Path) -> BaseException:
    """``e``, or where it is an OSError that names no file (a full disk's ENOSPC on write), the
    same error naming ``path``: the one error line then says which file could not be written."""
    if isinstance(e, OSError) and not e.filename and e.errno is not None:
        return OSError(e.errno, e.strerror or str(e), str(path))
    return e


def json_bytes(obj: Any) -> bytes:
    """Canonical JSON encoding: sorted keys, two-space indent, trailing newline."""
    return (json.dumps(obj, indent=2, sort_keys=True) + "\n").encode()


def read_json(path: str | Path, missing: str) -> Any:
    """The JSON in ``path``; DatasetError "PATH: missing (``missing``)" where it is not there, "PATH:
    not valid JSON (...)" where it does not parse."""
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise DatasetError(f"{path}: missing ({missing})") from None
    except ValueError as e:
        raise DatasetError(f"{path}: not valid JSON ({e})") from None


def atomic_write_json(path: Path, obj: Any) -> None:
    atomic_write_bytes(path, json_bytes(obj))


def npz_bytes(arrays: Mapping[str, np.ndarray], compress: bool = True) -> bytes:
    """Encode arrays as an ``.npz`` archive with fixed timestamps (byte-reproducible)."""
    buf = io.BytesIO()
    method = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(buf, "w") as zf:
        for name in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(f"{name}.npy", date_time=_ZIP_EPOCH)
            info.compress_type = method
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def atomic_write_npz(path: Path, arrays: Mapping[str, np.ndarray], compress: bool = True) -> None:
    atomic_write_bytes(path, npz_bytes(arrays, compress))


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()
