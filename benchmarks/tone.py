"""The tones of the occlusion map measured on every mesh we have (run from the repository root):

    .venv/bin/python benchmarks/tone.py [--viewpoints 162] [--resolution 1280x960] [--smooth 2]
        [--rays 512] [--save FOLDER]
    .venv/bin/python benchmarks/tone.py --stability [--perspective] [--levels N] [--meshes NAME ...]

For each mesh of ../shared/models and of pymeshlab's bundled samples (tests/sample_meshes),
`compute` once (the tone does not change the channel), then for each tone the vertex AO after
the face-to-vertex transfer and `--smooth` passes, over the vertices faces use: IQR (p75 - p25),
median, p5 and p95. Run in the bench environment (.venv-bench/bin/python, made by
`bash .ci/bench-setup`), each mesh also gets a line for ray-traced AO (raytraced.py, `--rays`
a side) through the same clip, linearly, and each tone says whether it meets SPEC §5's
legibility rule against it (IQR >= the reference's - 0.05, median >= the reference's - 0.25).
Then the synthetic checks of docs/tone.md: a sphere with one small dent, a
tiled cube and a gently bumped open plane must stay open and calm (share of vertices >= 0.8,
IQR); the inner ring of a torus and the floor of a slot in a box must be darker than their outer parts
(mean vertex AO of each); then issue 24's torus sweep, minor/major 0.25 to 0.9: mean PMI and
default map and `measure="visibility"` over the inner and the outer ring, under orthographic
(the default) and perspective views (and ray-traced AO in the bench environment).
`--save FOLDER`: the PMI per face of each mesh as FOLDER/NAME.npy (and the ray-traced AO as
NAME-reference.npy), to try tones on later.

`--stability [--perspective] [--levels N] [--meshes NAME ...]` measures only how the map moves with
the resolution (SPEC §3's small faces count their visible area), under orthographic views (the
default projection; `--perspective`: the paper's, k = 3): for each mesh of ../shared/models as it is
and subdivided until 90 % of its faces are under a pixel at 1280x960 (`--levels N`: N times), the
mean |vertex AO at one resolution - at another| per tone, `--viewpoints` views, for 1280x960 against
3840x2880 and 640x480 and 320x240 against 1280x960 (goal: a mean of 0.05 or less), and its 99th
percentile, with pixel-centre counts alone (`subpixel=False`) beside it at the first pair. An hour
or so.
"""
from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np
import pymeshlab

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import shapes  # noqa: E402  (the synthetic meshes the tests use)

from vbao_mesh import compute  # noqa: E402
from vbao_mesh.cli.options import parse_resolution  # noqa: E402
from vbao_mesh.engine.cameras import Cameras, bounding_sphere  # noqa: E402
from vbao_mesh.engine.mesh import subdivided, used_vertices  # noqa: E402
from vbao_mesh.engine.occlusion import (DEFAULT_CLIP, TONES, face_to_vertex,  # noqa: E402
                                        occlusion_from_pmi, smooth_vertex_values)
from vbao_mesh.engine.sphere import viewpoint_directions  # noqa: E402
from vbao_mesh.meshlab.meshfile import read_arrays  # noqa: E402

try:
    from raytraced import meets_legibility_rule, ray_traced_ao
except ImportError:  # Open3D: in the bench environment only
    ray_traced_ao = None

MODELS = Path(__file__).resolve().parents[2] / "shared" / "models"
SAMPLES = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes"
MESH_SUFFIXES = {".ply", ".obj", ".off", ".stl"}
STABILITY_PAIRS = (((1280, 960), (3840, 2880)), ((640, 480), (1280, 960)),
                   ((320, 240), (1280, 960)))   # (coarse, fine) resolutions compared
STABILITY_GOAL = 0.05                           # mean |delta vertex AO|, issue 33
MOSTLY_UNDER_A_PIXEL = 0.9                      # share of faces, to subdivide to


def vertex_ao(vertices: np.ndarray, faces: np.ndarray, pmi: np.ndarray, tone: str,
              smooth: int) -> np.ndarray:
    """Vertex AO (N,) of the PMI per face through `tone`, transferred and smoothed over the
    seen faces (SPEC §5, as `Result.ao_vertex`)."""
    face_ao, seen = occlusion_from_pmi(pmi, DEFAULT_CLIP, tone), np.isfinite(pmi)
    return smooth_vertex_values(faces, face_to_vertex(vertices, faces, face_ao, seen), smooth,
                                seen)


def spread(values: np.ndarray) -> dict[str, float]:
    p5, p25, median, p75, p95 = np.percentile(values, [5, 25, 50, 75, 95])
    return dict(iqr=p75 - p25, median=median, p5=p5, p95=p95, open=(values >= 0.8).mean())


def real_meshes() -> list[Path]:
    found = sorted(p for p in MODELS.glob("*") if p.suffix.lower() in MESH_SUFFIXES)
    return found + sorted(p for p in SAMPLES.rglob("*") if p.suffix.lower() in MESH_SUFFIXES)


def table(args: argparse.Namespace) -> None:
    print(f"vertex AO, {args.viewpoints} views, {args.resolution[0]}x{args.resolution[1]}, "
          f"clip {DEFAULT_CLIP}, {args.smooth} smoothing passes")
    print(f"{'mesh':<32} {'faces':>8} {'tone':<10} {'IQR':>5} {'median':>6} {'p5':>5} "
          f"{'p95':>5} {'>=0.8':>6}" + ("" if ray_traced_ao is None else "  SPEC §5 rule"))
    for path in real_meshes():
        try:
            vertices, faces = read_arrays(path)
        except ValueError as error:
            print(f"{path.parent.name}/{path.name:<32} skipped: {error}")
            continue
        start = time.perf_counter()
        result = compute(vertices, faces, viewpoints=args.viewpoints, resolution=args.resolution,
                         keep_counts=False)
        seconds = time.perf_counter() - start
        name = f"{path.parent.name}/{path.name}"
        if args.save:
            np.save(Path(args.save) / f"{path.parent.name}-{path.stem}.npy", result.pmi)
        used = used_vertices(faces, len(vertices))
        rows = {tone: spread(vertex_ao(vertices, faces, result.pmi, tone, args.smooth)[used])
                for tone in TONES}
        reference = None
        if ray_traced_ao is not None:
            ao = ray_traced_ao(vertices, faces, args.rays)
            if args.save:
                np.save(Path(args.save) / f"{path.parent.name}-{path.stem}-reference.npy", ao)
            reference = spread(vertex_ao(vertices, faces, -ao, "linear", args.smooth)[used])
            rows = {"ray-traced": reference, **rows}
        for tone, s in rows.items():
            rule = ""
            if reference is not None and tone != "ray-traced":
                rule = ("  meets" if meets_legibility_rule(s["iqr"], s["median"], reference["iqr"],
                                                           reference["median"]) else "  misses")
            print(f"{name:<32} {len(faces):>8} {tone:<10} {s['iqr']:5.2f} {s['median']:6.2f} "
                  f"{s['p5']:5.2f} {s['p95']:5.2f} {s['open']:6.1%}{rule}   ({seconds:.0f} s)",
                  flush=True)


def synthetic(args: argparse.Namespace) -> None:
    print("\nopen shapes: share of vertices >= 0.8 (>= 95 %) and IQR (<= 0.1)")
    open_shapes = {"dented sphere": shapes.dented_sphere(), "cube (16x16 a side)":
                   shapes.tiled_cube(16), "bumped plane": shapes.bumped_sheet()}
    for name, (vertices, faces) in open_shapes.items():
        result = compute(vertices, faces, viewpoints=args.viewpoints, resolution=args.resolution)
        for tone in TONES:
            s = spread(vertex_ao(vertices, faces, result.pmi, tone, args.smooth))
            print(f"{name:<22} {tone:<10} >=0.8 {s['open']:6.1%}  IQR {s['iqr']:.3f}  "
                  f"median {s['median']:.2f}  p5 {s['p5']:.2f}", flush=True)
    print("\nconcave parts darker: mean vertex AO, concave / outer")
    torus = shapes.torus()
    axis_distance = np.hypot(torus[0][:, 0], torus[0][:, 1])
    box = shapes.slotted_box()
    x, z = box[0][:, 0], box[0][:, 2]
    concave = {"torus (inner / outer ring)": (torus, axis_distance < 0.8, axis_distance > 1.2),
               "slotted box (floor / top)": (box, (z < -0.85) & (np.abs(x) < 0.1 + 1e-9),
                                             np.isclose(z, 0.5) & (np.abs(x) > 0.3))}
    for name, ((vertices, faces), inner, outer) in concave.items():
        result = compute(vertices, faces, viewpoints=args.viewpoints, resolution=args.resolution)
        for tone in TONES:
            ao = vertex_ao(vertices, faces, result.pmi, tone, args.smooth)
            print(f"{name:<28} {tone:<10} {ao[inner].mean():.2f} / {ao[outer].mean():.2f}",
                  flush=True)


TORUS_RATIOS = (0.25, 0.45, 0.6, 0.75, 0.9)  # minor / major radius of issue 24's sweep


def torus_sweep(args: argparse.Namespace) -> None:
    print("\ntorus sweep: mean per face over the inner ring (centroid nearer the axis than the "
          "major radius) / the outer ring")
    print(f"{'minor/major':>11} {'views':<13} {'PMI bits':>13} {'default map':>13} "
          f"{'visibility':>13}" + ("" if ray_traced_ao is None else f" {'ray-traced':>13}"))
    for ratio in TORUS_RATIOS:
        vertices, faces = shapes.torus(minor=ratio)
        inner = np.hypot(*vertices[faces].mean(axis=1)[:, :2].T) < 1.0
        traced = ("" if ray_traced_ao is None else
                  f" {pair(ray_traced_ao(vertices, faces, args.rays), inner):>13}")
        for views, orthographic in (("orthographic", True), ("perspective", False)):
            result = compute(vertices, faces, viewpoints=args.viewpoints,
                             resolution=args.resolution, orthographic=orthographic,
                             keep_counts=True)
            visibility = result.reweighted(None, measure="visibility").ao_face
            print(f"{ratio:>11} {views:<13} {pair(result.pmi, inner):>13} "
                  f"{pair(result.ao_face, inner):>13} {pair(visibility, inner):>13}{traced}",
                  flush=True)


def pair(values: np.ndarray, inner: np.ndarray) -> str:
    """'inner / outer': the means of `values` (F,) over the faces `inner` (F,) and the others."""
    return f"{values[inner].mean():.2f} / {values[~inner].mean():.2f}"


def projected_areas(cameras: Cameras, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Each face's projected area in pixels in each view, (V, F) float32."""
    right, up, forward = cameras.frames()
    scales = cameras.scales()
    a, b, c = faces.T
    areas = np.empty((len(cameras.eyes), len(faces)), np.float32)
    for view, eye in enumerate(cameras.eyes):
        offset = vertices - eye
        depth = 1.0 if cameras.orthographic else offset @ forward[view]
        x, y = (scales[view] * (offset @ axis[view]) / depth for axis in (right, up))
        areas[view] = 0.5 * np.abs((x[b] - x[a]) * (y[c] - y[a]) - (x[c] - x[a]) * (y[b] - y[a]))
    return areas


def under_a_pixel(vertices: np.ndarray, faces: np.ndarray, orthographic: bool) -> float:
    """Share of the faces whose projected area at 1280x960 is under a pixel, over 12 views."""
    centre, radius = bounding_sphere(vertices, faces)
    cameras = Cameras.around(centre, radius, viewpoint_directions(12), 3.0, (1280, 960),
                             orthographic)
    return float((projected_areas(cameras, vertices, faces) < 1.0).mean())


def mostly_under_a_pixel(vertices: np.ndarray, faces: np.ndarray, orthographic: bool
                         ) -> tuple[np.ndarray, np.ndarray, int]:
    """The mesh subdivided (midpoints) until MOSTLY_UNDER_A_PIXEL of its faces are under a pixel
    at 1280x960, and how many times."""
    levels = 0
    while under_a_pixel(vertices, faces, orthographic) < MOSTLY_UNDER_A_PIXEL:
        vertices, faces = subdivided(vertices, faces, 1)
        levels += 1
    return vertices, faces, levels


def stability_rows(name: str, vertices: np.ndarray, faces: np.ndarray,
                   args: argparse.Namespace) -> None:
    """Print the mesh's mean |delta vertex AO| per tone for each of STABILITY_PAIRS, and with
    pixel-centre counts for the first, with the seconds of each compute."""
    used = used_vertices(faces, len(vertices))
    runs = [(resolution, True) for resolution in sorted({r for pair in STABILITY_PAIRS
                                                         for r in pair})]
    runs += [(resolution, False) for resolution in STABILITY_PAIRS[0]]
    maps, seconds = {}, {}
    for resolution, subpixel in runs:
        start = time.perf_counter()
        pmi = compute(vertices, faces, viewpoints=args.viewpoints, resolution=resolution,
                      orthographic=not args.perspective, subpixel=subpixel).pmi
        seconds[resolution, subpixel] = time.perf_counter() - start
        maps[resolution, subpixel] = {tone: vertex_ao(vertices, faces, pmi, tone,
                                                      args.smooth)[used] for tone in TONES}
    share = under_a_pixel(vertices, faces, not args.perspective)
    rows = [(pair, True) for pair in STABILITY_PAIRS] + [(STABILITY_PAIRS[0], False)]
    for (coarse, fine), subpixel in rows:
        deltas = {tone: np.abs(maps[coarse, subpixel][tone] - maps[fine, subpixel][tone])
                  for tone in TONES}
        moved = "  ".join(f"{tone} {delta.mean():.3f} / {np.percentile(delta, 99):.3f}"
                          for tone, delta in deltas.items())
        pair = f"{coarse[0]}x{coarse[1]} / {fine[0]}x{fine[1]}"
        counts = "areas" if subpixel else "centres"
        print(f"{name:<14} {len(faces):>10,} {share:10.0%}  {pair:<20} {counts:<8} {moved}   "
              f"({seconds[coarse, subpixel]:.0f} s, {seconds[fine, subpixel]:.0f} s)",
              flush=True)


def stability(args: argparse.Namespace) -> None:
    print(f"resolution stability: mean |delta vertex AO| over the vertices, {args.viewpoints} "
          f"views, {'perspective' if args.perspective else 'orthographic'}, {args.smooth} "
          f"smoothing passes, goal <= {STABILITY_GOAL}; 'under 1 px': share of the faces whose "
          "projection at 1280x960 is under a pixel (12 views); counts: SPEC §3's (areas) or "
          f"--no-subpixel's (centres); load {os.getloadavg()[0]:.1f}")
    print(f"{'mesh':<14} {'faces':>10} {'under 1 px':>10}  {'resolutions':<20} {'counts':<8} "
          "mean / p99 |delta AO| per tone   (seconds of each)")
    for path in sorted(p for p in MODELS.glob("*") if p.suffix.lower() in MESH_SUFFIXES):
        if args.meshes and path.stem not in args.meshes:
            continue
        vertices, faces = read_arrays(path)
        stability_rows(path.stem, vertices, faces, args)
        if args.levels is None:
            vertices, faces, levels = mostly_under_a_pixel(vertices, faces, not args.perspective)
        else:
            vertices, faces, levels = *subdivided(vertices, faces, args.levels), args.levels
        if levels:
            stability_rows(f"{path.stem} x{levels}", vertices, faces, args)
    print(f"load {os.getloadavg()[0]:.1f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--viewpoints", type=int, default=162)
    parser.add_argument("--resolution", type=parse_resolution, default=(1280, 960))
    parser.add_argument("--smooth", type=int, default=2)
    parser.add_argument("--rays", type=int, default=512)
    parser.add_argument("--stability", action="store_true")
    parser.add_argument("--perspective", action="store_true",
                        help="the paper's perspective views, not orthographic (--stability)")
    parser.add_argument("--levels", type=int, metavar="N",
                        help="subdivide N times, not until 90 %% of the faces are under a pixel "
                             "(--stability)")
    parser.add_argument("--meshes", nargs="+", metavar="NAME",
                        help="only these meshes of ../shared/models, by stem (--stability)")
    parser.add_argument("--save", metavar="FOLDER")
    args = parser.parse_args()
    if args.stability:
        stability(args)
        return
    table(args)
    synthetic(args)
    torus_sweep(args)


if __name__ == "__main__":
    main()
