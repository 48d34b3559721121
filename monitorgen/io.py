"""File input and output that never leaves a half-written file: write to a temporary name, then rename.

Images are RGB uint8 (or uint16 for mattes and depth) numpy arrays; PNG is lossless and its bytes are a
pure function of the pixels, so the same pixels give the same files (the determinism tests rely on it).
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from .errors import MonitorgenError


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_FILE_MODE = 0o666 & ~_umask()


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file in the same folder and an atomic rename.

    ``mkstemp`` creates 0600 files; the final file gets the ordinary mode (0666 less the umask) so a capture
    written by one user can be read by others, as a plain ``open(..., "w")`` would allow.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            f.write(data)
        os.chmod(tmp, _FILE_MODE)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def write_json(path: str | Path, obj: Any) -> None:
    atomic_write_bytes(path, (json.dumps(obj, indent=1, sort_keys=False) + "\n").encode())


def read_json(path: str | Path) -> Any:
    path = Path(path)
    try:
        return json.loads(path.read_text())
    except FileNotFoundError:
        raise MonitorgenError(f"{path}: file not found") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise MonitorgenError(f"{path}: not valid JSON ({e})") from None


def encode_image(image: np.ndarray, ext: str = ".png", jpeg_quality: int = 95) -> bytes:
    """Encode an RGB/gray uint8 or uint16 array; RGB is stored as RGB (OpenCV's BGR is handled here)."""
    arr = image
    if arr.ndim == 3 and arr.shape[2] == 3:
        arr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_JPEG_QUALITY, jpeg_quality] if ext.lower() in (".jpg", ".jpeg") else []
    ok, buf = cv2.imencode(ext, arr, params)
    if not ok:
        raise ValueError(f"could not encode an image of shape {image.shape} as {ext}")
    return buf.tobytes()


def write_image(path: str | Path, image: np.ndarray, jpeg_quality: int = 95) -> None:
    """Write an image atomically; the format follows the suffix (.png lossless, .jpg lossy)."""
    path = Path(path)
    atomic_write_bytes(path, encode_image(image, path.suffix, jpeg_quality))


def read_image(path: str | Path, unchanged: bool = False) -> np.ndarray:
    """Read an image as RGB uint8 (or as stored with ``unchanged=True``, e.g. 16-bit PNG).

    Raises :class:`MonitorgenError` naming the file when it is missing or cannot be decoded.
    """
    path = Path(path)
    if not path.is_file():
        raise MonitorgenError(f"{path}: file not found")
    data = np.fromfile(str(path), dtype=np.uint8)
    flag = cv2.IMREAD_UNCHANGED if unchanged else cv2.IMREAD_COLOR
    img = cv2.imdecode(data, flag) if data.size else None
    if img is None:
        raise MonitorgenError(f"{path}: not a readable image")
    if img.ndim == 3 and img.shape[2] == 3:
        img = cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
    elif img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2RGB)
    return img


def replace_dir(tmp: Path, final: Path) -> None:
    """Move a completed temporary folder into place, replacing a stale one of the same name."""
    if final.exists():
        shutil.rmtree(final)
    os.replace(tmp, final)
