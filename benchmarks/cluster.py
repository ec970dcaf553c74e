"""Benchmarks of the Dask paths, printing wall seconds (run from the repository root):

    .venv/bin/python benchmarks/cluster.py batch [--copies 8] [--rounds 1] [--batch-first] [OPTION]
    .venv/bin/python benchmarks/cluster.py split [--views 2562] [--resolution WxH] [--rounds 1]
        [--split-first] [--stream]

`batch`: COPIES links to each of ../shared/models' five meshes through `vbao ao -o DIR` and
`vbao batch -o DIR --workers 2` (both with the OPTIONs), back to back, the order alternating
round by round.
`split`: beast subdivided twice at edge midpoints (`engine.mesh.subdivided`, 1,033,888 faces),
`compute` local against `compute(client=...)` on a LocalCluster of two workers, each run in a
fresh process (`split-side`), the order alternating round by round: wall seconds of `compute`
(the cluster's start apart), peak resident memory of the coordinating process and of each
worker, and every result compared bit for bit.
"""
from __future__ import annotations

import argparse
import contextlib
import json
import resource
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


CHANNEL = ("a_v", "p_v", "p_o", "vmi", "pmi", "pmi_v", "seen", "ao_face")


def peak_mib() -> float:
    """This process's peak resident memory so far, MiB."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def split_side(side: str, views: int, resolution: tuple[int, int], stream: bool,
               save: Path) -> None:
    """In this process: one `compute` of the subdivided beast, local or on a LocalCluster of two
    workers; its channel (and counts, if kept) saved to `save`, one JSON line printed."""
    import vbao_mesh
    from vbao_mesh.cluster.client import cluster_client
    from vbao_mesh.engine.mesh import subdivided
    from vbao_mesh.meshlab.meshfile import read_arrays
    vertices, faces = subdivided(*read_arrays(MODELS / "beast.ply"), 2)
    options = dict(viewpoints=views, resolution=resolution, keep_counts=False if stream else None)
    with contextlib.ExitStack() as stack:
        start = time.perf_counter()
        client = stack.enter_context(cluster_client(workers=2)) if side == "split" else None
        started = time.perf_counter() - start
        start = time.perf_counter()
        result = vbao_mesh.compute(vertices, faces, **options, client=client)
        took = time.perf_counter() - start
        workers = sorted(client.run(peak_mib).values()) if client else []
    arrays = {name: getattr(result, name) for name in CHANNEL}
    if result.pixel_counts is not None:
        arrays.update({f"counts_{part}": getattr(result.counts(), part)
                       for part in ("indptr", "indices", "data")})
    np.savez(save, mi=result.mi, **arrays)
    print(json.dumps({"faces": len(faces), "seconds": took, "cluster_start": started,
                      "peak_mib": peak_mib(), "workers_peak_mib": workers,
                      "counts_kept": result.pixel_counts is not None}), flush=True)


def split(views: int, resolution: tuple[int, int], rounds: int, first: int,
          stream: bool) -> None:
    """Each side in a fresh process of its own (so that each peak memory is its own), the order
    alternating round by round; then every round's results compared bit for bit."""
    print(f"{views} views, {resolution[0]}x{resolution[1]}"
          + (", keep_counts=False" if stream else ""), flush=True)
    sides = {"local": "local", "split": "2 workers"}
    with tempfile.TemporaryDirectory() as folder:
        saved = []
        for round_ in range(rounds):
            for side in list(sides)[::1 if (round_ + first) % 2 == 0 else -1]:
                path = Path(folder) / f"{side}-{round_}.npz"
                command = [sys.executable, __file__, "split-side", "--side", side, "--views",
                           str(views), "--resolution", "x".join(map(str, resolution)),
                           "--save", str(path), *(["--stream"] if stream else [])]
                found = json.loads(subprocess.run(command, check=True, stdout=subprocess.PIPE,
                                                  text=True).stdout.splitlines()[-1])
                workers = " + ".join(f"{mib:.0f}" for mib in found["workers_peak_mib"])
                print(f"round {round_ + 1}: {sides[side]}: {found['faces']} faces, "
                      f"{found['seconds']:.1f} s, peak {found['peak_mib']:.0f} MiB"
                      + (f" + workers {workers} MiB (cluster start {found['cluster_start']:.1f}"
                         " s, not counted)" if workers else "")
                      + f"; counts kept: {found['counts_kept']}", flush=True)
                saved.append(path)
        results = [np.load(path) for path in saved]
        same = all(set(result) == set(results[0]) and all(
            result[name].tobytes() == results[0][name].tobytes() for name in result)
            for result in results)
        print("every result equal, bit for bit:", same, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("which", choices=["batch", "split", "split-side"])
    parser.add_argument("--side", choices=["local", "split"], help="split-side: which")
    parser.add_argument("--save", type=Path, help="split-side: where its result goes (.npz)")
    parser.add_argument("--copies", type=int, default=8)
    parser.add_argument("--views", type=int, default=2562)
    parser.add_argument("--resolution", default="1280x960")
    parser.add_argument("--rounds", type=int, default=1)
    parser.add_argument("--stream", action="store_true",
                        help="split: keep_counts=False (the workers make the channel's sums)")
    parser.add_argument("--batch-first", action="store_true",
                        help="batch: start with vbao batch (rounds alternate from there)")
    parser.add_argument("--split-first", action="store_true",
                        help="split: start with the 2 workers (rounds alternate from there)")
    args, options = parser.parse_known_args()
    resolution = tuple(int(v) for v in args.resolution.split("x"))
    if args.which == "batch":
        batch(args.copies, args.rounds, int(args.batch_first), options)
    elif args.which == "split":
        split(args.views, resolution, args.rounds, int(args.split_first), args.stream)
    else:
        split_side(args.side, args.views, resolution, args.stream, args.save)


if __name__ == "__main__":
    main()
