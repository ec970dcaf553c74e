"""The longest a single kernel runs in one `compute`, per kernel: what VBAO_KERNEL_SECONDS (the
bound on one kernel's running time) must stay well above.

    .venv/bin/python benchmarks/kernel_seconds.py ../shared/models/bunny.obj --levels 3

rasterises the mesh, midpoint-subdivided `levels` times (bunny: 69,451 faces, 4.4 M at 3), at
the default 162 viewpoints of 1280x960, and prints, per kernel, how many waits saw it run and
the longest of them in seconds, as the waits measure it (from the first look that finds it
running, PoCL's compile at its first launch apart), and the whole compute's wall time.
"""
from __future__ import annotations

import argparse
import collections
import time

from vbao_mesh import compute
from vbao_mesh.engine import opencl
from vbao_mesh.engine.mesh import subdivided
from vbao_mesh.meshlab.meshfile import read_arrays


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mesh")
    parser.add_argument("--levels", type=int, default=0, help="midpoint subdivisions")
    parser.add_argument("--viewpoints", type=int, default=162)
    parser.add_argument("--resolution", default="1280x960")
    parser.add_argument("--keep-counts", choices=["yes", "no", "auto"], default="auto")
    args = parser.parse_args()
    vertices, faces = subdivided(*read_arrays(args.mesh), args.levels)
    width, height = (int(side) for side in args.resolution.split("x"))
    began: dict[str, float] = {}
    longest: dict[str, float] = collections.defaultdict(float)
    seen: collections.Counter = collections.Counter()

    def observed(what: str, state: str) -> None:
        if state == "running":
            began[what] = time.monotonic()
        else:
            longest[what] = max(longest[what], time.monotonic() - began.pop(what))
            seen[what] += 1
    opencl.observe_waits(observed)
    wall = time.perf_counter()
    result = compute(vertices, faces, viewpoints=args.viewpoints, resolution=(width, height),
                     keep_counts={"yes": True, "no": False, "auto": None}[args.keep_counts])
    wall = time.perf_counter() - wall
    print(f"{len(faces)} faces, {args.viewpoints} views of {width}x{height} on {result.device}")
    for what in sorted(longest):
        print(f"  {what}: {seen[what]} waits, the longest {longest[what]:.2f} s")
    print(f"  compute: {wall:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
