"""Benchmarks of the Dask paths, printing wall seconds (run from the repository root):

    .venv/bin/python benchmarks/cluster.py batch [--copies 8] [--rounds 1] [--batch-first] [OPTION]
    .venv/bin/python benchmarks/cluster.py split [--views 2562] [--resolution WxH] [--stream]

`batch`: COPIES links to each of ../shared/models' five meshes through `vbao ao -o DIR` and
`vbao batch -o DIR --workers 2` (both with the OPTIONs), back to back, the order alternating
round by round.
`split`: beast subdivided twice at edge midpoints (1,033,888 faces), `compute` local against
`compute(client=...)` on a LocalCluster of two workers, interleaved, with the results compared.
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

MODELS = Path(__file__).resolve().parents[2] / "shared" / "models"
VBAO = str(Path(sys.executable).with_name("vbao"))


def seconds(command: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(command, check=False, stdout=subprocess.DEVNULL)
    return time.perf_counter() - start


def batch(copies: int, rounds: int, first: int, options: list[str]) -> None:
    with tempfile.TemporaryDirectory() as folder:
        inputs = Path(folder) / "in"
        inputs.mkdir()
        for model in sorted(MODELS.glob("*.*")):
            if model.suffix in (".ply", ".obj"):
                for number in range(copies):
                    (inputs / f"{model.stem}{number}{model.suffix}").symlink_to(model)
        files = sorted(map(str, inputs.iterdir()))
        runs = {"vbao ao -o DIR": lambda out: [VBAO, "ao", *files, "-o", out],
                "vbao batch --workers 2": lambda out: [VBAO, "batch", *files, "-o", out,
                                                       "--workers", "2"]}
        print(f"{len(files)} files, options {' '.join(options) or '(defaults)'}")
        for round_ in range(rounds):  # the order alternates: A B, B A, ...
            for name, command in list(runs.items())[::1 if (round_ + first) % 2 == 0 else -1]:
                out = Path(folder) / f"out-{round_}-{name.split()[-1]}"
                out.mkdir()
                took = seconds(command(str(out)) + ["--quiet", *options])
                written = len(list(out.glob("*.ply")))
                print(f"round {round_ + 1}: {name}: {took:.1f} s ({written} written)", flush=True)


def subdivided(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each triangle cut into four at its edge midpoints (shared edges share a midpoint)."""
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    unique, inverse = np.unique(edges, axis=0, return_inverse=True)
    middle = (len(vertices) + inverse.reshape(-1, 3)).astype(faces.dtype)
    a, b, c = faces.T
    ab, bc, ca = middle.T
    finer = np.concatenate([np.stack(t, axis=1) for t in
                            ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return np.vstack([vertices, vertices[unique].mean(axis=1)]), finer


def split(views: int, resolution: tuple[int, int], rounds: int, stream: bool) -> None:
    import vbao_mesh
    from vbao_mesh.cluster.client import cluster_client
    from vbao_mesh.meshlab.meshfile import read_arrays
    vertices, faces = read_arrays(MODELS / "beast.ply")
    for _ in range(2):
        vertices, faces = subdivided(vertices, faces)
    print(f"{len(faces)} faces, {views} views, {resolution[0]}x{resolution[1]}"
          + (", keep_counts=False" if stream else ""), flush=True)
    options = dict(viewpoints=views, resolution=resolution, keep_counts=False if stream else None)
    with cluster_client(workers=2) as client:
        results = {}
        for round_ in range(rounds):
            for name in ("local", "2 workers"):
                start = time.perf_counter()
                results[name] = vbao_mesh.compute(
                    vertices, faces, **options, client=client if name != "local" else None)
                print(f"round {round_ + 1}: {name}: {time.perf_counter() - start:.1f} s",
                      flush=True)
        same = all(np.array_equal(getattr(results["local"], name), getattr(results["2 workers"],
                                  name), equal_nan=True) for name in ("pmi", "vmi", "pmi_v"))
        print("results equal:", same, "; counts kept:", results["local"].pixel_counts is not None)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("which", choices=["batch", "split"])
    parser.add_argument("--copies", type=int, default=8)
    parser.add_argument("--views", type=int, default=2562)
    parser.add_argument("--resolution", default="1280x960")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--stream", action="store_true",
                        help="split: keep_counts=False (the workers make the channel's sums)")
    parser.add_argument("--batch-first", action="store_true",
                        help="batch: start with vbao batch (rounds alternate from there)")
    args, options = parser.parse_known_args()
    if args.which == "batch":
        batch(args.copies, args.rounds, int(args.batch_first), options)
    else:
        split(args.views, tuple(int(v) for v in args.resolution.split("x")), args.rounds,
              args.stream)


if __name__ == "__main__":
    main()
