"""The map against ray-traced ambient occlusion (run from the repository root, in the bench
environment that `bash .ci/bench-setup` makes):

    .venv-bench/bin/python benchmarks/fidelity.py [--viewpoints 642] [--resolution 1280x960]
        [--rays 512] [--smooth 2] [--only NAME ...] [--save FOLDER]

The reference is the paper's formula (8) per face, ray-traced with Embree (raytraced.py:
`--rays` cosine-weighted rays a side from each barycentre, both sides, the open one taken, no
distance limit). Faces of zero area have no reference and are left out of every figure.

For each shared mesh of ../shared/models, a torus (minor/major 0.45, tests/shapes.py) and a box
whose walls have a thickness and whose top has an opening (`thick_box_with_opening`: its inner
walls see the sky through the opening alone; tests/shapes.py's box_with_opening has 20 faces
whose outer sides are all open), the Spearman rank correlation per face with the reference,
each with its seconds:
- -PMI under perspective views (k = 3, the paper's) and under orthographic views;
- -PMI under perspective views with each count scaled by (depth / k R)^2, the count the face
  would have at the depth of the bounding sphere's centre (a correction of perspective's
  closeness bias, from the same counts; its seconds include the perspective run's);
- the default map (`compute`'s ao_face with its defaults);
- `measure="visibility"` (formula (8) from the same counts, the default views);
- MeshLab's ambient occlusion (`compute_scalar_ambient_occlusion`, 64 rays, its face quality)
  on the mesh as it is, moved to its bounding sphere's centre, and moved there and scaled to a
  unit bounding radius (as `vbao compare` runs it: the filter's rays leave their faces by an
  offset that does not grow with the mesh).
Unseen faces (PMI NaN) rank as the most occluded. Each mesh's header also gives the share of
faces at the reference's largest value (1 where they see the whole sky: 50 % of the torus, 56 %
of the box) and the highest rho a map that ties none of them can reach (`tie_ceiling`).

Then SPEC §5's legibility figures: vertex AO IQR (p75 - p25) and median after the
face-to-vertex transfer and `--smooth` passes, over the vertices faces use, for the default map
and for the ray-traced AO through the same 2-98 percentile clip (linearly, as `linear` maps
PMI), and on the real scans whether the default map meets the rule (IQR at least the
reference's - 0.05, median at least the reference's - 0.25). `--save FOLDER`: each mesh's
reference and PMI per face as FOLDER/NAME-reference.npy and NAME-pmi.npy (the default views),
to try tones on later.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pymeshlab
import scipy.sparse
import scipy.stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import shapes  # noqa: E402  (the synthetic meshes the tests use)
from raytraced import meets_legibility_rule, ray_traced_ao  # noqa: E402
from tone import MODELS, spread, vertex_ao  # noqa: E402

from vbao_mesh import compute  # noqa: E402
from vbao_mesh.cli.options import parse_resolution  # noqa: E402
from vbao_mesh.engine.cameras import bounding_sphere  # noqa: E402
from vbao_mesh.engine.levels import DEFAULT_VIEWPOINTS  # noqa: E402
from vbao_mesh.engine.channel import information_channel  # noqa: E402
from vbao_mesh.engine.mesh import used_vertices  # noqa: E402
from vbao_mesh.meshlab.meshfile import read_arrays  # noqa: E402

SCANS = ("beast.ply", "lucy.ply", "nefertiti.ply", "dragon.ply", "bunny.obj")
MESHLAB_RAYS = 64


def thick_box_with_opening(n: int = 16, opening: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """The boundary of a solid of n^3 voxels over [-1, 1]^3 whose inner (n - 2)^3 voxels are
    hollow and whose top layer has a square opening of `opening` x `opening` voxels over the
    middle: an outer wall, a hollow inside seen only through the opening, and the opening's
    sides; two triangles per voxel face, watertight."""
    solid = np.ones((n + 2, n + 2, n + 2), dtype=bool)  # padded by a layer of empty voxels
    solid[[0, -1], :, :] = solid[:, [0, -1], :] = solid[:, :, [0, -1]] = False
    solid[2:-2, 2:-2, 2:-2] = False
    middle = slice((n - opening) // 2 + 1, (n + opening) // 2 + 1)
    solid[middle, middle, -2] = False
    quads = []
    for axis in range(3):
        step = np.zeros(3, dtype=np.int64)
        step[axis] = 1
        change = np.diff(solid.astype(np.int8), axis=axis)  # +1: empty -> solid along the axis
        for sign in (1, -1):
            cells = np.argwhere(change == sign)
            corner = cells + step  # the lattice point where the face lies, in padded voxels
            u, v = np.eye(3, dtype=np.int64)[[(axis + 1) % 3, (axis + 2) % 3]]
            if sign > 0:
                u, v = v, u  # wound so that the normal points out of the solid
            quads.append(np.stack([corner, corner + u, corner + u + v, corner + v], axis=1))
    corners = np.concatenate(quads)
    points, index = np.unique(corners.reshape(-1, 3), axis=0, return_inverse=True)
    index = index.reshape(-1, 4)
    faces = np.concatenate([index[:, [0, 1, 2]], index[:, [0, 2, 3]]])
    return (points - 1) * (2.0 / n) - 1.0, faces


def depth_corrected_pmi(result) -> np.ndarray:
    """PMI (F,) from a perspective result's kept counts, each a(v, o) scaled by
    (depth of the face's centroid in view v / k R)^2: the projected area it would have at the
    bounding sphere centre's depth."""
    counts = result.counts().tocoo()
    cameras = result.cameras()
    forward = cameras.frames()[2]
    centroid = result.vertices[result.faces].mean(axis=1)
    depth = np.einsum("ij,ij->i", centroid[counts.col] - cameras.eyes[counts.row],
                      forward[counts.row])
    scale = (depth / (result.distance * result.radius)) ** 2
    corrected = scipy.sparse.csr_array((counts.data * scale, (counts.row, counts.col)),
                                       shape=counts.shape)
    return information_channel(corrected).pmi


def meshlab_face_ao(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """MeshLab's face quality (F,) after compute_scalar_ambient_occlusion, MESHLAB_RAYS rays."""
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces))
    meshset.compute_scalar_ambient_occlusion(rays=MESHLAB_RAYS)
    return meshset.current_mesh().face_scalar_array().copy()


def rank_correlation(values: np.ndarray, reference: np.ndarray) -> float:
    """Spearman's rho between `values` (F,; NaN ranks lowest, as unseen) and the reference over
    the faces that have one."""
    keep = np.isfinite(reference)
    return float(scipy.stats.spearmanr(np.nan_to_num(values[keep], nan=-np.inf),
                                       reference[keep]).statistic)


def tie_ceiling(reference: np.ndarray) -> float:
    """The highest Spearman rho against `reference` (F,; NaN left out) of any values with no
    ties: rho between its tied ranks and the same ranks with the ties broken (in any order; it
    is sqrt(1 - t^3) for one tie of a share t of the faces)."""
    finite = reference[np.isfinite(reference)]
    return float(scipy.stats.spearmanr(finite, scipy.stats.rankdata(finite, method="ordinal"))
                 .statistic)


def timed(function, *args, **kwargs):
    start = time.perf_counter()
    value = function(*args, **kwargs)
    return value, time.perf_counter() - start


def meshes(only: list[str]) -> list[tuple[str, np.ndarray, np.ndarray]]:
    found = [(name.split(".")[0], *read_arrays(MODELS / name)) for name in SCANS
             if (MODELS / name).exists()]
    found += [("torus 0.45", *shapes.torus()), ("box with opening", *thick_box_with_opening())]
    return [mesh for mesh in found if not only or mesh[0] in only]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--viewpoints", type=int, default=DEFAULT_VIEWPOINTS)
    parser.add_argument("--resolution", type=parse_resolution, default=(1280, 960))
    parser.add_argument("--rays", type=int, default=512)
    parser.add_argument("--smooth", type=int, default=2)
    parser.add_argument("--only", nargs="*", default=[], metavar="NAME")
    parser.add_argument("--save", metavar="FOLDER")
    args = parser.parse_args()
    options = dict(viewpoints=args.viewpoints, resolution=args.resolution)
    print(f"Spearman rho per face against ray-traced formula (8) ({args.rays} cosine-weighted "
          f"rays a side, both sides); {args.viewpoints} views at "
          f"{args.resolution[0]}x{args.resolution[1]}; seconds in brackets")
    legible = []
    for name, vertices, faces in meshes(args.only):
        reference, ray_seconds = timed(ray_traced_ao, vertices, faces, args.rays)
        row = {}
        perspective, seconds = timed(compute, vertices, faces, orthographic=False,
                                     keep_counts=True, **options)
        row["perspective -PMI"] = (-perspective.pmi, seconds)
        corrected, extra = timed(depth_corrected_pmi, perspective)
        row["perspective, depth-corrected"] = (-corrected, seconds + extra)
        orthographic, seconds = timed(compute, vertices, faces, orthographic=True, **options)
        row["orthographic -PMI"] = (-orthographic.pmi, seconds)
        default, seconds = timed(compute, vertices, faces, **options)
        row["default map"] = (default.ao_face, seconds)
        visibility, seconds = timed(compute, vertices, faces, measure="visibility", **options)
        row["visibility"] = (visibility.ao_face, seconds)
        row["MeshLab AO"] = timed(meshlab_face_ao, vertices, faces)
        centre, radius = bounding_sphere(vertices, faces)
        row["MeshLab AO centred"] = timed(meshlab_face_ao, vertices - centre, faces)
        row["MeshLab AO centred, radius 1"] = timed(meshlab_face_ao, (vertices - centre) / radius,
                                                    faces)
        finite = reference[np.isfinite(reference)]
        print(f"\n{name}: {len(faces):,} faces, reference {ray_seconds:.1f} s, "
              f"mean {finite.mean():.3f}, {np.mean(finite == finite.max()):.1%} of the faces at "
              f"its largest value {finite.max():g} (a map that ties none reaches at most "
              f"{tie_ceiling(reference):.3f})", flush=True)
        for label, (values, seconds) in row.items():
            print(f"  {label:<30} {rank_correlation(values, reference):6.3f}  ({seconds:.2f} s)",
                  flush=True)
        if args.save:
            np.save(Path(args.save) / f"{name}-reference.npy", reference)
            np.save(Path(args.save) / f"{name}-pmi.npy", default.pmi)
        used = used_vertices(faces, len(vertices))
        clipped = vertex_ao(vertices, faces, -reference, "linear", args.smooth)
        legible.append((name, spread(default.ao_vertex(args.smooth)[used]), spread(clipped[used])))
    print(f"\nlegibility (SPEC §5): vertex AO IQR / median, {args.smooth} smoothing passes; "
          "the reference through the same clip")
    print(f"{'mesh':<18} {'default map':>13} {'ray-traced':>13}  rule on the real scans")
    for name, ours, reference in legible:
        rule = ""
        if name in {scan.split(".")[0] for scan in SCANS}:
            meets = meets_legibility_rule(ours["iqr"], ours["median"], reference["iqr"],
                                          reference["median"])
            rule = "meets" if meets else "misses"
        print(f"{name:<18} {ours['iqr']:6.2f} / {ours['median']:4.2f} {reference['iqr']:6.2f} / "
              f"{reference['median']:4.2f}  {rule}")


if __name__ == "__main__":
    main()
