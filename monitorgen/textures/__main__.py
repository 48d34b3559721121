"""``python -m monitorgen.textures [--out FILE] [--size PX] [--seed K] [--per-family N]``: a contact sheet of
all 47 generated texture families."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ..io import write_image
from ..sheet import contact_sheet
from .families import DTD_CATEGORIES, generate_texture


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="Contact sheet of all 47 generated texture families.")
    parser.add_argument("--out", type=Path, default=Path("textures_sheet.png"))
    parser.add_argument("--size", type=int, default=256)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--per-family", type=int, default=1, help="textures per family")
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    tiles = [(name, generate_texture(name, args.size, rng)) for name in DTD_CATEGORIES for _ in range(args.per_family)]
    sheet = contact_sheet(tiles, columns=8, tile=200)
    write_image(args.out, sheet, jpeg_quality=85)  # (used when --out ends in .jpg)
    print(f"wrote {args.out} ({len(tiles)} textures)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
