"""``python -m monitorgen.testsets ROOT [--out FILE] [--per-set N]``: the contact sheet of a test-sets root
(:func:`monitorgen.testsets.preview.write_sheet`; ROOT is ``monitorgen testsets --out ROOT``)."""

from __future__ import annotations

import argparse
from pathlib import Path

from .preview import write_sheet


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description="Contact sheet of a test-sets root (monitorgen testsets --out ROOT).")
    parser.add_argument("root", type=Path)
    parser.add_argument("--out", type=Path, default=Path("testsets_preview.jpg"))
    parser.add_argument("--per-set", type=int, default=2)
    args = parser.parse_args(argv)
    print(write_sheet(args.root, args.out, args.per_set))


if __name__ == "__main__":
    main()
