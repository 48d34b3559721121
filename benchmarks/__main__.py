"""Run every benchmark module (or those named on the command line: ``python -m benchmarks capture``).

Each module runs in a fresh process: a renderer's idle GL threads, a pinned CPU affinity, thread-pool and
allocator settings of one benchmark must not slow the next (measured: the mask pipeline took 27 ms per pose
after the capture benchmark in the same process, 18-19 ms alone).
"""

from __future__ import annotations

import pkgutil
import subprocess
import sys
import time

import benchmarks


def main(argv: list[str]) -> int:
    names = sorted(m.name for m in pkgutil.iter_modules(benchmarks.__path__) if m.name.startswith("bench_"))
    wanted = [n for n in names if not argv or n.removeprefix("bench_") in argv]
    unknown = set(argv) - {n.removeprefix("bench_") for n in names}
    if unknown:
        print(f"Error: no benchmark named {', '.join(sorted(unknown))}; known: "
              f"{', '.join(n.removeprefix('bench_') for n in names)}", file=sys.stderr)
        return 2
    failed = False
    for name in wanted:
        print(f"\n=== {name.removeprefix('bench_')} ===", flush=True)
        t0 = time.perf_counter()
        rc = subprocess.call([sys.executable, "-c", f"import benchmarks.{name} as b; b.main()"])
        print(f"({time.perf_counter() - t0:.0f} s)" + (f" exit status {rc}" if rc else ""), flush=True)
        failed = failed or rc != 0
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
