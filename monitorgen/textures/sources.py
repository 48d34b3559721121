"""The two texture sources the capture loop draws from: :class:`GeneratedTextures` (the default: a random DTD
category, then a texture of it) and :class:`FolderTextures` (``--texture-dir``: the user's images, checked
before a capture writes anything), and :func:`fit_texture` (a centre crop resized to the texture's size).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import MonitorgenError
from .families import DTD_CATEGORIES, generate_texture


IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff")


def fit_texture(image: np.ndarray, size: int) -> np.ndarray:
    """Centre-crop an RGB image to a square, then resize it to ``size`` x ``size`` (area interpolation)."""
    h, w = image.shape[:2]
    side = min(h, w)
    y, x = (h - side) // 2, (w - side) // 2
    square = image[y : y + side, x : x + side]
    if side == size:
        return np.ascontiguousarray(square)
    interp = cv2.INTER_AREA if side > size else cv2.INTER_CUBIC
    return cv2.resize(square, (size, size), interpolation=interp)


class GeneratedTextures:
    """The default source: a random DTD category, then a texture of it, both drawn from the caller's rng.

    The manifest name ``generated:<category>:seed=<s>`` is enough to regenerate the texture:
    ``generate_texture(category, size, np.random.default_rng(s))``.
    """

    def __init__(self, size: int = 512):
        self.size = size

    def sample(self, rng: np.random.Generator) -> tuple[str, np.ndarray]:
        category = DTD_CATEGORIES[int(rng.integers(len(DTD_CATEGORIES)))]
        seed = int(rng.integers(0, 2**31 - 1))
        return f"generated:{category}:seed={seed}", generate_texture(category, self.size, np.random.default_rng(seed))


_MAGIC = (b"\xff\xd8\xff", b"\x89PNG\r\n\x1a\n", b"BM", b"II*\x00", b"MM\x00*")


class FolderTextures:
    """Textures from a folder of the user's images (searched recursively), e.g. a DTD copy's ``dtd/images``.

    Validation happens at construction so that a capture fails before it writes anything: the folder must
    exist, be a folder, and hold at least one ``.jpg/.jpeg/.png/.bmp/.tif(f)`` file (hidden files and folders,
    whose names start with a dot, are ignored), and every such file must
    start with its format's signature (a cheap header check: reading a few bytes of each of DTD's 5,640
    files takes well under a second, where decoding them all would take a minute). A file that passes the
    check but still fails to decode when drawn raises :class:`MonitorgenError` naming it then.
    Files are sorted, so the same seed draws the same files.
    """

    def __init__(self, root: str | Path, size: int = 512):
        root = Path(root)
        if not root.exists():
            raise MonitorgenError(f"texture dir {root}: does not exist")
        if not root.is_dir():
            raise MonitorgenError(f"texture dir {root}: is not a directory")
        files = sorted(
            p for p in root.rglob("*")
            if p.suffix.lower() in IMAGE_SUFFIXES and p.is_file()
            # hidden entries (macOS "._x.jpg" resource forks, ".thumbnails/") are not the user's images
            and not any(part.startswith(".") for part in p.relative_to(root).parts)
        )
        if not files:
            raise MonitorgenError(f"texture dir {root}: holds no images ({', '.join(IMAGE_SUFFIXES)})")
        for path in files:
            try:
                with open(path, "rb") as f:
                    head = f.read(8)
            except OSError as e:
                raise MonitorgenError(f"texture {path}: cannot be read ({e.strerror})") from None
            if not head.startswith(_MAGIC):
                raise MonitorgenError(f"texture {path}: not a readable image (no JPEG/PNG/BMP/TIFF header)")
        self.root = root
        self.files = files
        self.size = size

    def __len__(self) -> int:
        return len(self.files)

    def sample(self, rng: np.random.Generator) -> tuple[str, np.ndarray]:
        path = self.files[int(rng.integers(len(self.files)))]
        data = np.fromfile(str(path), dtype=np.uint8)
        image = cv2.imdecode(data, cv2.IMREAD_COLOR) if data.size else None
        if image is None:
            raise MonitorgenError(f"texture {path}: not a readable image")
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        return f"dir:{path.relative_to(self.root).as_posix()}", fit_texture(image, self.size)


def texture_source(texture_dir: Path | None, size: int) -> GeneratedTextures | FolderTextures:
    """The generator when ``texture_dir`` is None, else the (validated) folder."""
    return GeneratedTextures(size) if texture_dir is None else FolderTextures(texture_dir, size)
