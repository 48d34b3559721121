"""The picture of what :mod:`monitorgen.refraction` does (``python -m monitorgen.refraction_sheet``): a few
clean capture poses' textured frames as MuJoCo draws them, the same frames refracted, and their difference x4,
in one contact sheet. A job apart from the library module, as the capture drives refraction and this picture
drives the capture."""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .capture import PoseRenderer
from .config import CaptureConfig
from .io import write_image
from .realism import RealismConfig
from .sheet import contact_sheet


def main(argv: list[str] | None = None) -> int:
    """``python -m monitorgen.refraction_sheet --out refraction.jpg``: a few clean capture poses' textured frames as
    MuJoCo draws them and refracted, with their difference (a picture of what this module does)."""
    parser = argparse.ArgumentParser(description=main.__doc__)
    parser.add_argument("--out", type=Path, default=Path("refraction_examples.jpg"))
    parser.add_argument("--poses", type=int, default=2)
    parser.add_argument("--seed", type=int, default=110)
    parser.add_argument("--size", type=int, default=320)
    args = parser.parse_args(argv)
    frames = {}
    for refraction in (False, True):
        cfg = CaptureConfig(out=Path("unused"), poses=args.poses, textures=1, size=args.size, seed=args.seed,
                            progress=False, realism=RealismConfig(enabled=False, refraction=refraction))
        renderer = PoseRenderer(cfg)
        try:
            frames[refraction] = [renderer.draw(renderer.plan(i)) for i in range(args.poses)]
        finally:
            renderer.close()
    tiles = []
    for pose, (off, on) in enumerate(zip(frames[False], frames[True])):
        a, b = off.frames["textured_00"], on.frames["textured_00"]
        diff = np.clip(4 * np.abs(a.astype(int) - b).max(axis=2), 0, 255).astype(np.uint8)
        shift = on.record["refraction"]["shift_px_mean"]
        tiles += [(f"pose {pose}: as MuJoCo draws it", a), (f"refracted (mean shift {shift:.1f} px)", b),
                  ("difference x4", np.repeat(diff[..., None], 3, axis=2))]
    write_image(args.out, contact_sheet(tiles, columns=3, tile=args.size), jpeg_quality=85)
    print(f"wrote {args.out}")
    return 0



if __name__ == "__main__":
    raise SystemExit(main())
