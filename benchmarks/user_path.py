"""The host side of what users run, step by step (run from the repository root):

    .venv/bin/python benchmarks/user_path.py MESH [--subdivide L] [--viewpoints N]
        [--resolution WxH] [--runs 1] [--paths cli,filter,compute]

For MESH (subdivided L times with engine.mesh.subdivided: beast 2 -> 1,033,888 faces, 3 ->
4,135,552), warm (a first small compute builds the kernels), it times, in this process:
  cli      `vbao ao MESH OUT` as the CLI runs it (cli.main: reading and checking the file, the
           filter, writing the output file), MESH written to a binary PLY first if subdivided;
  filter   the pymeshlab filter (meshlab.filter.apply) on a MeshSet already holding the mesh;
  compute  `compute` of the mesh's arrays alone.
Each step is a function of the package wrapped to add up its wall seconds and the CPU seconds
of its thread (and of the whole process, kernels' threads included), nested as they call each
other; `(rest)` is what a step spends outside the steps listed under it. "rasterise" is the
rasteriser's kernels and their reads (not the host's to cut), with the channel's sums of the
counts running beside it on their own thread (listed on their own line, not nested: they
overlap). With `--runs N`, each figure is the median of the N runs' (and `(rest)` the
step's median less its steps' medians). Prints the machine and its load (1, 5 and 15
minutes) before and after.
Defaults are compute's (viewpoints, resolution); `--viewpoints 642 --resolution 320x240` is the
setting that reaches MeshLab's default quality on beast.
"""
from __future__ import annotations

import argparse
import contextlib
import functools
import os
import platform
import tempfile
import threading
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pymeshlab

import vbao_mesh
import vbao_mesh.meshlab as meshlab_package
from vbao_mesh import compute
from vbao_mesh.cli import ao as cli_ao
from vbao_mesh.cli.main import main as cli_main
from vbao_mesh.engine import api, channel, occlusion, raster
from vbao_mesh.engine.mesh import subdivided
from vbao_mesh.meshlab import filter as meshlab_filter
from vbao_mesh.meshlab import meshfile
from vbao_mesh.meshlab.meshfile import read_arrays

MAIN = threading.main_thread().ident
SUMS = "channel sums of the counts (summing thread, beside rasterise)"


class Steps:
    """Wall and CPU seconds of wrapped functions, keyed by the path of steps calling them."""

    def __init__(self):
        self.stack: list[str] = []
        self.times: dict[tuple[str, ...], list[float]] = defaultdict(lambda: [0.0, 0.0, 0.0])
        self.order: list[tuple[str, ...]] = []

    def clear(self) -> None:
        self.times.clear()

    @contextlib.contextmanager
    def step(self, label: str):
        on_main = threading.get_ident() == MAIN
        key = tuple(self.stack) + (label,) if on_main else (SUMS,)
        if key not in self.order:
            self.order.append(key)
        if on_main:
            self.stack.append(label)
        wall, cpu, process = time.perf_counter(), time.thread_time(), time.process_time()
        try:
            yield
        finally:
            times = self.times[key]
            times[0] += time.perf_counter() - wall
            times[1] += time.thread_time() - cpu
            times[2] += time.process_time() - process if on_main else 0.0
            if on_main:
                self.stack.pop()

    def wrap(self, owner, name: str, label: str, kind=None) -> None:
        """Replace owner.name (a function, or a method of the given kind: staticmethod,
        classmethod) with one that times each call as `label`."""
        original = owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)
        function = original.__func__ if kind is not None else original

        @functools.wraps(function)
        def timed(*args, **kwargs):
            with self.step(label):
                return function(*args, **kwargs)
        setattr(owner, name, kind(timed) if kind is not None else timed)

    def table(self, title: str, root: tuple[str, ...]) -> list[str]:
        lines = [title, f"{'step':<66} {'wall s':>8} {'CPU s':>8} {'process CPU s':>14}"]

        def children(key):
            return [k for k in self.order if len(k) == len(key) + 1 and k[:len(key)] == key
                    and k in self.times]

        def show(key, depth):
            wall, cpu, process = self.times[key]
            lines.append(f"{'  ' * depth + key[-1]:<66} {wall:8.3f} {cpu:8.3f} {process:14.3f}")
            under = children(key)
            if under:
                rest = [self.times[key][i] - sum(self.times[k][i] for k in under)
                        for i in range(3)]
                for k in under:
                    show(k, depth + 1)
                lines.append(f"{'  ' * (depth + 1) + '(rest)':<66} {rest[0]:8.3f} "
                             f"{rest[1]:8.3f} {rest[2]:14.3f}")
        show(root, 0)
        if (SUMS,) in self.times:
            wall, cpu, _ = self.times[(SUMS,)]
            lines.append(f"{SUMS:<66} {wall:8.3f} {cpu:8.3f}")
        return lines


def instrument(steps: Steps) -> None:
    """Wrap the steps of the CLI, the filter and compute."""
    wrap = steps.wrap
    # vbao ao
    wrap(cli_ao, "check_target", "check the output path")
    wrap(cli_ao, "load_meshset", "read the mesh file")
    wrap(meshfile, "check_mesh_file", "check the file's bytes (meshcheck)")
    wrap(meshfile, "_load", "pymeshlab reads the file")
    wrap(cli_ao, "carried_textures", "textures to carry")
    wrap(meshlab_package, "apply", "the filter (meshlab.apply)")
    wrap(cli_ao, "save_mesh", "write the output file")
    # the filter
    wrap(meshlab_filter, "checked_options", "option checks")
    wrap(meshlab_filter, "mesh_arrays", "mesh to arrays")
    wrap(meshlab_filter, "compute", "compute")
    wrap(channel.ViewMeasures, "made", "view measures (a streamed run's second pass: kernels)")
    wrap(meshlab_filter, "store_result", "store the result in the mesh")
    wrap(meshlab_filter, "most_occluded_pmi", "most_occluded_pmi")
    wrap(meshlab_filter, "set_attribute", "set_attribute (custom attributes)")
    wrap(api.Result, "ao_vertex", "Result.ao_vertex")
    wrap(api, "face_to_vertex", "face_to_vertex")
    wrap(api, "smooth_vertex_values", "smooth_vertex_values")
    for name in ("compute_scalar_by_function_per_vertex", "compute_color_by_function_per_vertex",
                 "compute_scalar_by_function_per_face",
                 "compute_new_custom_scalar_attribute_per_face",
                 "compute_new_custom_scalar_attribute_per_vertex"):
        wrap(pymeshlab.MeshSet, name, f"MeshSet.{name}")
    wrap(meshlab_filter, "summary", "summary (report)")
    # compute
    wrap(api, "checked_mesh", "checked_mesh")
    wrap(api, "viewpoint_directions", "viewpoint_directions")
    wrap(api, "bounding_sphere", "bounding_sphere")
    wrap(api.Cameras, "around", "Cameras.around", staticmethod)
    wrap(raster.Rasteriser, "__init__", "Rasteriser (mesh to the device)")
    wrap(raster, "spatial_order", "spatial_order")
    wrap(raster.UnitFrame, "of", "UnitFrame.of", classmethod)
    wrap(raster, "numbered_by_first_use", "numbered_by_first_use")
    wrap(raster, "camera_table", "camera_table")
    wrap(api, "used_vertices", "used_vertices")
    wrap(api._LevelRun, "__init__", "level run set-up (host counts, sums)")
    wrap(api._LevelRun, "up_to", "rasterise (kernels and reads) and p(o), PMI")
    wrap(channel.FaceMeasures, "of", "FaceMeasures.of (p(v), p(o), PMI)", classmethod)
    wrap(channel.BlockSums, "of", "channel sums", classmethod)
    wrap(api._LevelRun, "channel", "channel (kept counts' view sums: kernel)")
    wrap(api, "_occlusion", "ao_face (clip, tone)")
    wrap(occlusion, "_fitted_on_tied", "the tone's fit (percentiles, lattice)")
    wrap(occlusion, "tied_within_tolerance", "tied_within_tolerance")


def machine() -> str:
    model = next((line.split(":", 1)[1].strip() for line in
                  Path("/proc/cpuinfo").read_text().splitlines()
                  if line.startswith("model name")), platform.processor())
    return f"{model}, {os.cpu_count()} cores, {platform.python_implementation()} " \
           f"{platform.python_version()}, numpy {np.__version__}"


def load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("mesh", type=Path)
    parser.add_argument("--subdivide", type=int, default=0)
    parser.add_argument("--viewpoints", type=int, default=None)
    parser.add_argument("--resolution", default=None, help="WxH (default compute's)")
    parser.add_argument("--runs", type=int, default=1)
    parser.add_argument("--paths", default="cli,filter,compute")
    args = parser.parse_args()
    paths = args.paths.split(",")
    options: dict = {}
    if args.viewpoints is not None:
        options["viewpoints"] = args.viewpoints
    if args.resolution is not None:
        options["resolution"] = tuple(int(side) for side in args.resolution.split("x"))
    print(f"machine: {machine()}")
    print(f"load before: {load()} (1, 5, 15 min)")
    vertices, faces = subdivided(*read_arrays(args.mesh), args.subdivide)
    result = compute(vertices, faces, viewpoints=12, resolution=(64, 48))   # builds the kernels
    print(f"{args.mesh.name}, subdivided {args.subdivide}: {len(faces):,} faces, "
          f"{len(vertices):,} vertices; device {result.device}; "
          f"options {options or 'compute defaults'}", flush=True)
    steps = Steps()
    instrument(steps)
    with tempfile.TemporaryDirectory(prefix="vbao-user-path-") as folder:
        source = args.mesh
        if args.subdivide:
            source = Path(folder) / f"{args.mesh.stem}-{args.subdivide}.ply"
            written = pymeshlab.MeshSet()
            written.add_mesh(pymeshlab.Mesh(vertices, faces.astype(np.int32)))
            written.save_current_mesh(str(source), binary=True)
        cli_options = [f"--{name}={value if name == 'viewpoints' else 'x'.join(map(str, value))}"
                       for name, value in options.items()]
        runs = {
            "cli": (("vbao ao",), lambda: _succeeded(cli_main([
                "ao", str(source), str(Path(folder) / "out.ply"), "--quiet", "--force",
                *cli_options]))),
            "filter": (("the filter (meshlab.apply)",), lambda: vbao_mesh.meshlab.apply(
                _meshset(source), **options)),
            "compute": (("compute",), lambda: meshlab_filter.compute(vertices, faces, **options)),
        }
        for path in paths:
            root, run = runs[path]
            runs_times = []
            for _ in range(args.runs):
                steps.clear()
                with steps.step(root[0]) if path == "cli" else contextlib.nullcontext():
                    run()
                runs_times.append({key: list(value) for key, value in steps.times.items()})
            steps.times.clear()
            steps.times.update({key: list(np.median([times.get(key, [0.0] * 3)
                                                     for times in runs_times], axis=0))
                                for key in runs_times[0]})
            print()
            print("\n".join(steps.table(f"== {path}", root)), flush=True)
    print(f"\nload after: {load()} (1, 5, 15 min)")


def _succeeded(status: int) -> None:
    if status != 0:
        raise SystemExit(f"vbao ao exited {status}")


def _meshset(source: Path) -> pymeshlab.MeshSet:
    """A MeshSet holding the mesh file (read outside the timed steps)."""
    meshset = pymeshlab.MeshSet()
    meshset.load_new_mesh(str(source))
    return meshset


if __name__ == "__main__":
    main()
