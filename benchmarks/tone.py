"""The tones of the occlusion map measured on every mesh we have (run from the repository root):

    .venv/bin/python benchmarks/tone.py [--viewpoints 162] [--resolution 1280x960] [--smooth 2]
        [--rays 512] [--stability] [--save FOLDER]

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
(the default) and perspective views (and ray-traced AO in the bench environment). `--stability`: mean |vertex AO at 1280x960 - at 3840x2880| on beast
subdivided twice (1,033,888 faces), 42 views, per tone; then the same with the counts of faces
under AREA_COUNTED pixels replaced by their projected area wherever they are counted at all, the
SPEC §3 change docs/tone.md proposes (two runs of a million faces: a minute or two).
`--save FOLDER`: the PMI per face of each mesh as FOLDER/NAME.npy (and the ray-traced AO as
NAME-reference.npy), to try tones on later.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pymeshlab
import scipy.sparse

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import shapes  # noqa: E402  (the synthetic meshes the tests use)

from vbao_mesh import compute  # noqa: E402
from vbao_mesh.cli.options import parse_resolution  # noqa: E402
from vbao_mesh.engine.cameras import Cameras  # noqa: E402
from vbao_mesh.engine.channel import information_channel  # noqa: E402
from vbao_mesh.engine.mesh import subdivided, used_vertices  # noqa: E402
from vbao_mesh.engine.occlusion import (DEFAULT_CLIP, TONES, face_to_vertex,  # noqa: E402
                                        occlusion_from_pmi, smooth_vertex_values)
from vbao_mesh.meshlab.meshfile import read_arrays  # noqa: E402

try:
    from raytraced import meets_legibility_rule, ray_traced_ao
except ImportError:  # Open3D: in the bench environment only
    ray_traced_ao = None

MODELS = Path(__file__).resolve().parents[2] / "shared" / "models"
SAMPLES = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes"
MESH_SUFFIXES = {".ply", ".obj", ".off", ".stl"}
AREA_COUNTED = 4.0  # pixels: faces smaller than this count their projected area (--stability)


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
    """Each face's projected area in pixels in each perspective view, (V, F) float32."""
    right, up, forward = cameras.frames()
    scales = cameras.scales()
    a, b, c = faces.T
    areas = np.empty((len(cameras.eyes), len(faces)), np.float32)
    for view, eye in enumerate(cameras.eyes):
        offset = vertices - eye
        depth = offset @ forward[view]
        x, y = (scales[view] * (offset @ axis[view]) / depth for axis in (right, up))
        areas[view] = 0.5 * np.abs((x[b] - x[a]) * (y[c] - y[a]) - (x[c] - x[a]) * (y[b] - y[a]))
    return areas


def area_counted_pmi(result, vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """PMI (F,) from `result`'s kept counts with every count a(v, o) > 0 of a face under
    AREA_COUNTED pixels in view v replaced by its projected area there."""
    counts = result.counts().tocoo()
    area = projected_areas(result.cameras(), vertices, faces)[counts.row, counts.col]
    data = np.where(area < AREA_COUNTED, area, counts.data.astype(np.float64))
    return information_channel(scipy.sparse.csr_array((data, (counts.row, counts.col)),
                                                      shape=counts.shape)).pmi


def stability(args: argparse.Namespace) -> None:
    vertices, faces = subdivided(*read_arrays(MODELS / "beast.ply"), 2)
    print(f"\nresolution stability: beast subdivided twice ({len(faces):,} faces), 42 views, "
          "mean |vertex AO 1280x960 - 3840x2880|")
    results = [compute(vertices, faces, viewpoints=42, resolution=resolution, keep_counts=True)
               for resolution in ((1280, 960), (3840, 2880))]
    if args.save:
        for result, size in zip(results, ("coarse", "fine")):
            np.save(Path(args.save) / f"beast-x2-{size}.npy", result.pmi)
    area_counted = [area_counted_pmi(result, vertices, faces) for result in results]
    for counts, (coarse_pmi, fine_pmi) in (("SPEC counts", [r.pmi for r in results]),
                                           (f"area under {AREA_COUNTED:g} px", area_counted)):
        for tone in TONES:
            coarse, fine = (vertex_ao(vertices, faces, pmi, tone, args.smooth)
                            for pmi in (coarse_pmi, fine_pmi))
            print(f"{counts:<18} {tone:<10} {np.abs(coarse - fine).mean():.3f}", flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--viewpoints", type=int, default=162)
    parser.add_argument("--resolution", type=parse_resolution, default=(1280, 960))
    parser.add_argument("--smooth", type=int, default=2)
    parser.add_argument("--rays", type=int, default=512)
    parser.add_argument("--stability", action="store_true")
    parser.add_argument("--save", metavar="FOLDER")
    args = parser.parse_args()
    table(args)
    synthetic(args)
    torus_sweep(args)
    if args.stability:
        stability(args)


if __name__ == "__main__":
    main()
