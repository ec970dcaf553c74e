"""The bake against ray-traced ambient occlusion and against Embree texel bakes (run from the
repository root, in the bench environment that `bash .ci/bench-setup` makes):

    .venv-bench/bin/python benchmarks/bake.py [--size 1024] [--points 20000] [--rays 512]
        [--viewpoints 162] [--resolution 1280x960] [--only NAME ...] [--no-speed]

Fidelity, per shared mesh of ../shared/models (none has UVs: each is unwrapped by the bake's
xatlas, once, and those UVs serve every texture below): `--points` random points on the surface (faces drawn by area, barycentric coordinates
uniform), and at each the reference, ray-traced AO with Embree through Open3D: `--rays`
cosine-weighted rays (a Fibonacci spiral on the unit disk lifted to the hemisphere, turned by a
seeded random angle per point) from the point, offset by 1e-5 bounding radii along the face's
normal, on both sides, with no distance limit; the side with more rays escaping is the open
one, its share of escaping rays the point's AO (as Blender and aobaker bake, two-sided here as
our map is). Against it, Spearman's rank correlation of
- our texels: the baked texture sampled bilinearly at the point's UV;
- our vertex AO (`compute`'s `ao_vertex`, the default smoothing) interpolated barycentrically;
- MeshLab's route: xatlas UVs, then `compute_texmap_from_color` from our vertex colours, the
  texture sampled at the point's UV;
- a 64-ray per-texel bake: Embree at every texel centre of our UVs (the texel's surface point
  and face normal, as SPEC §7 maps them), the gutter filled from the nearest texel, sampled at
  the point's UV.

Detail: a box on a ground plane of two triangles (the box without a bottom, 10 triangles): the
ground's texels within 0.25 box sides of the box, and those farther than 1, by their mean AO;
the same for our vertex AO interpolated there (the ground's four vertices lie at its corners)
and for Embree's AO at those texels on the ground's upper side.

Speed (one mesh, the first of --only, else dragon): `compute` as `vbao ao` runs it, the bake at
1024^2 and 2048^2 texels over the same xatlas UVs (the unwrap timed apart, once), and Embree
texel bakes of 64 and 256 rays at 1024^2 (the texel mapping and the scene included), in one
run, with their ratios. xatlas may run past $VBAO_UNWRAP_SECONDS (600 s) on a busy machine:
raise it.
"""
from __future__ import annotations

import argparse
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import open3d
import pymeshlab
import scipy.ndimage
import scipy.stats

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
import shapes  # noqa: E402  (the synthetic meshes the tests use)

from vbao_mesh import bake, compute  # noqa: E402
from vbao_mesh.applications.bake.unwrap import new_uvs  # noqa: E402
from vbao_mesh.cli.options import parse_resolution  # noqa: E402
from vbao_mesh.engine.cameras import Cameras, bounding_sphere  # noqa: E402
from vbao_mesh.meshlab import DEFAULT_SMOOTHING  # noqa: E402
from vbao_mesh.meshlab.aotexture import png_levels  # noqa: E402
from vbao_mesh.meshlab.meshfile import read_arrays  # noqa: E402
from vbao_mesh.meshlab.wedges import split_by_uv  # noqa: E402
from vbao_mesh.pictures.render import rasterise  # noqa: E402
from vbao_mesh.pictures.textured import sample_bilinear  # noqa: E402

MODELS = Path(__file__).resolve().parents[2] / "shared" / "models"
SCANS = ("dragon.ply", "beast.ply", "bunny.obj", "nefertiti.ply", "lucy.ply")
OFFSET = 1e-5          # bounding radii: how far along the normal rays start
CHUNK_RAYS = 1 << 22   # rays cast at a time (100 MiB of float32 rays)
TEXEL_RAYS = (64, 256)


def cosine_directions(rays: int) -> np.ndarray:
    """(rays, 3) unit directions about +z, cosine-weighted: a Fibonacci spiral of equal-area
    points on the unit disk lifted to the hemisphere (Malley's method)."""
    i = np.arange(rays) + 0.5
    radius = np.sqrt(i / rays)
    angle = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([radius * np.cos(angle), radius * np.sin(angle),
                     np.sqrt(1.0 - radius * radius)], axis=1)


class RayTracer:
    """Embree (Open3D) on a mesh moved into its bounding sphere's unit frame."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray) -> None:
        self.centre, self.radius = bounding_sphere(vertices, faces)
        self.scene = open3d.t.geometry.RaycastingScene()
        self.scene.add_triangles(open3d.core.Tensor(self.unit(vertices).astype(np.float32)),
                                 open3d.core.Tensor(faces.astype(np.uint32)))

    def unit(self, points: np.ndarray) -> np.ndarray:
        return (points - self.centre) / self.radius

    def ao(self, points: np.ndarray, normals: np.ndarray, rays: int, seed: int = 0,
           both_sides: bool = True) -> np.ndarray:
        """AO (P,) in [0, 1] at points (P, 3) with unit normals (P, 3): the share of `rays`
        cosine-weighted rays that escape, on the more open side (or the normal's side)."""
        origin = self.unit(points)
        helper = np.where((np.abs(normals[:, 0]) > 0.9)[:, None], [0.0, 1.0, 0.0],
                          [1.0, 0.0, 0.0])
        tangent = np.cross(normals, helper)
        tangent /= np.linalg.norm(tangent, axis=1)[:, None]
        bitangent = np.cross(normals, tangent)
        turn = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, len(points))[:, None]
        tangent, bitangent = (np.cos(turn) * tangent + np.sin(turn) * bitangent,
                              np.cos(turn) * bitangent - np.sin(turn) * tangent)
        local = cosine_directions(rays)
        escaped = np.zeros((2, len(points)))
        per_chunk = max(1, CHUNK_RAYS // rays)
        for first in range(0, len(points), per_chunk):
            part = slice(first, first + per_chunk)
            for side, sign in enumerate((1.0, -1.0) if both_sides else (1.0,)):
                n = sign * normals[part]
                directions = (local[None, :, 0:1] * tangent[part, None, :]
                              + local[None, :, 1:2] * bitangent[part, None, :]
                              + local[None, :, 2:3] * n[:, None, :])
                start = np.broadcast_to((origin[part] + OFFSET * n)[:, None, :],
                                        directions.shape)
                cast = np.concatenate([start, directions], axis=-1).reshape(-1, 6)
                hit = self.scene.test_occlusions(open3d.core.Tensor(cast.astype(np.float32)))
                escaped[side, part] = 1.0 - hit.numpy().reshape(-1, rays).mean(axis=1)
        return escaped.max(axis=0)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit geometric normals (F, 3); zero-area faces get +z (they are never drawn)."""
    corners = vertices[faces]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normal, axis=1, keepdims=True)
    return np.where(length > 0, normal / np.where(length > 0, length, 1.0), [0.0, 0.0, 1.0])


def surface_points(vertices: np.ndarray, faces: np.ndarray, count: int,
                   seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(face (P,), barycentric weights (P, 3)) of `count` points uniform on the surface."""
    rng = np.random.default_rng(seed)
    corners = vertices[faces]
    area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0],
                                   corners[:, 2] - corners[:, 0]), axis=1)
    face = rng.choice(len(faces), size=count, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(count)), rng.random(count)
    return face, np.stack([1.0 - r1, r1 * (1.0 - r2), r1 * r2], axis=1)


def texel_surface(vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray,
                  size: tuple[int, int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(covered (H, W) bool, face (T,), weights (T, 3)) of the texels whose centre lies in a
    UV triangle (SPEC §7: the lowest face index where they overlap): our own rasteriser draws
    the UV layout, flat at z = 0, in one orthographic view whose pixels are the texels."""
    if size[0] != size[1]:
        raise ValueError("texel_surface draws square textures only")
    flat = np.column_stack([uvs.reshape(-1, 2), np.zeros(3 * len(faces))])
    layout = np.arange(3 * len(faces)).reshape(-1, 3)
    # looking down -z from 1 above the square's centre, image up +v, half-height 1/2
    camera = Cameras(np.array([[0.5, 0.5, 1.0]]), np.array([0.5, 0.5, 0.0]),
                     2.0 * math.asin(0.5), tuple(size), orthographic=True)
    fragments = rasterise(flat, layout, camera)[0]
    return fragments.covered, fragments.face[fragments.covered], fragments.weights


def embree_texel_bake(tracer: RayTracer, vertices: np.ndarray, faces: np.ndarray,
                      uvs: np.ndarray, size: tuple[int, int], rays: int) -> np.ndarray:
    """A texture (H, W): Embree's AO at every covered texel's surface point, the gutter filled
    from the nearest covered texel."""
    covered, face, weights = texel_surface(vertices, faces, uvs, size)
    points = np.einsum("tk,tkc->tc", weights, vertices[faces[face]])
    texture = np.zeros(covered.shape)
    texture[covered] = tracer.ao(points, face_normals(vertices, faces)[face], rays)
    nearest = scipy.ndimage.distance_transform_edt(~covered, return_distances=False,
                                                   return_indices=True)
    return texture[tuple(nearest)]


def meshlab_route(vertices: np.ndarray, faces: np.ndarray, uvs: np.ndarray,
                  vertex_ao: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """MeshLab's way to an AO texture (H, W) over xatlas's UVs (F, 3, 2): our vertex AO as
    grey vertex colours, then `compute_texmap_from_color` (vertices split where the UVs
    differ, as its per-vertex texture coordinates need)."""
    source, split_faces, vertex_uvs = split_by_uv(faces, uvs)
    grey = np.repeat(vertex_ao[source][:, None], 3, axis=1)
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices[source], split_faces.astype(np.int32),
                                    v_color_matrix=np.column_stack([grey, np.ones(len(grey))]),
                                    v_tex_coords_matrix=vertex_uvs))
    meshset.compute_texcoord_transfer_vertex_to_wedge()
    meshset.compute_texmap_from_color(textname="meshlab-route.png", textw=size[0],
                                      texth=size[1])
    with tempfile.TemporaryDirectory(prefix="vbao-bench-") as private:
        saved = Path(private) / "meshlab-route.png"
        meshset.current_mesh().texture("meshlab-route.png").save(str(saved))
        return png_levels(saved.read_bytes(), "MeshLab's texture")


def point_uvs(uvs: np.ndarray, face: np.ndarray, weights: np.ndarray) -> np.ndarray:
    return np.einsum("pk,pkc->pc", weights, uvs[face])


def spearman(values: np.ndarray, reference: np.ndarray) -> float:
    return float(scipy.stats.spearmanr(values, reference).statistic)


def timed(function, *args, **kwargs):
    start = time.perf_counter()
    value = function(*args, **kwargs)
    return value, time.perf_counter() - start


def unwrapped(vertices: np.ndarray, faces: np.ndarray, size: int) -> tuple[np.ndarray, float]:
    """xatlas's UVs as the bake makes them (charts 8 texels apart at `size`), and seconds."""
    (uvs, _), seconds = timed(new_uvs, vertices, faces, (size, size), 8)
    return uvs, seconds


def fidelity(name: str, vertices: np.ndarray, faces: np.ndarray, args, options: dict) -> None:
    size = (args.size, args.size)
    uvs, unwrap_seconds = unwrapped(vertices, faces, args.size)
    tracer = RayTracer(vertices, faces)
    face, weights = surface_points(vertices, faces, args.points)
    points = np.einsum("pk,pkc->pc", weights, vertices[faces[face]])
    reference, ray_seconds = timed(tracer.ao, points, face_normals(vertices, faces)[face],
                                   args.rays, seed=2)
    baked, bake_seconds = timed(bake, vertices, faces, uvs=uvs, size=args.size, **options)
    result, compute_seconds = timed(compute, vertices, faces, **options)   # as vbao ao runs
    at_uvs = point_uvs(uvs, face, weights)
    vertex_ao = result.ao_vertex(DEFAULT_SMOOTHING)
    ours = sample_bilinear(baked.texture, at_uvs)
    interpolated = np.einsum("pk,pk->p", weights, vertex_ao[faces[face]])
    meshlab, meshlab_seconds = timed(meshlab_route, vertices, faces, uvs, vertex_ao, size)
    embree, embree_seconds = timed(embree_texel_bake, tracer, vertices, faces, uvs, size,
                                   TEXEL_RAYS[0])
    print(f"\n{name}: {len(faces):,} faces, {args.points:,} points, xatlas {unwrap_seconds:.1f} "
          f"s (once, for all), reference {ray_seconds:.1f} s, unseen texels "
          f"{baked.unseen_texels}, overlap {baked.overlap_share:.2%}")
    for label, values, seconds in (
            (f"our texels ({size[0]}^2)", ours, bake_seconds),
            ("our vertex AO, interpolated", interpolated, compute_seconds),
            ("MeshLab route (xatlas + texmap)", sample_bilinear(meshlab, at_uvs),
             meshlab_seconds + compute_seconds),
            (f"Embree {TEXEL_RAYS[0]}-ray texel bake", sample_bilinear(embree, at_uvs),
             embree_seconds)):
        print(f"  {label:<34} {spearman(values, reference):6.3f}  ({seconds:.2f} s)",
              flush=True)


def detail(args, options: dict) -> None:
    vertices, faces = shapes.box_on_ground()
    ground = 2   # its first two faces
    baked = bake(vertices, faces, size=args.size, **options)
    covered, face, weights = texel_surface(vertices, faces, baked.uvs, (args.size, args.size))
    on_ground = face < ground
    points = np.einsum("tk,tkc->tc", weights, vertices[faces[face]])[on_ground]
    gap = np.maximum(np.abs(points[:, [0, 2]]) - 0.5, 0.0).max(axis=1)  # to the box, in sides
    texels = baked.texture[covered][on_ground]
    vertex_ao = baked.result.ao_vertex(DEFAULT_SMOOTHING)
    interpolated = np.einsum("tk,tk->t", weights[on_ground],
                             vertex_ao[faces[face[on_ground]]])
    tracer = RayTracer(vertices, faces)
    # the ground's normal is +y; its underside, open to everything, is no AO of interest
    traced = tracer.ao(points, face_normals(vertices, faces)[face[on_ground]], args.rays,
                       both_sides=False)
    near, far = gap < 0.25, gap > 1.0
    print(f"\ndetail: a unit box on a ground of 2 triangles ({args.size}^2 texels; ground "
          f"texels within 0.25 of the box: {near.sum():,}, beyond 1: {far.sum():,})")
    for label, values in (("our texels", texels), ("our vertex AO, interpolated", interpolated),
                          (f"Embree, {args.rays} rays", traced)):
        print(f"  {label:<30} near {values[near].mean():.3f}  far {values[far].mean():.3f}  "
              f"difference {values[far].mean() - values[near].mean():+.3f}")


def speed(name: str, vertices: np.ndarray, faces: np.ndarray, options: dict) -> None:
    uvs, unwrap_seconds = unwrapped(vertices, faces, 1024)
    _, ao_seconds = timed(compute, vertices, faces, **options)
    rows = [("vbao ao (compute)", ao_seconds)]
    for side in (1024, 2048):
        _, seconds = timed(bake, vertices, faces, uvs=uvs, size=side, **options)
        rows.append((f"bake {side}^2", seconds))
    tracer, build = timed(RayTracer, vertices, faces)
    for rays in TEXEL_RAYS:
        _, seconds = timed(embree_texel_bake, tracer, vertices, faces, uvs, (1024, 1024), rays)
        rows.append((f"Embree {rays}-ray texel bake 1024^2", seconds + build))
    base = dict(rows)["bake 1024^2"]
    print(f"\nspeed: {name}, {len(faces):,} faces, wall seconds and the ratio to the bake at "
          f"1024^2 (the same xatlas UVs for all; unwrapping them took {unwrap_seconds:.1f} s)")
    for label, seconds in rows:
        print(f"  {label:<36} {seconds:8.2f} s  {seconds / base:6.2f}x")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", type=int, default=1024)
    parser.add_argument("--points", type=int, default=20000)
    parser.add_argument("--rays", type=int, default=512)
    parser.add_argument("--viewpoints", type=int, default=162)
    parser.add_argument("--resolution", type=parse_resolution, default=(1280, 960))
    parser.add_argument("--only", nargs="*", default=[], metavar="NAME")
    parser.add_argument("--no-speed", dest="speed", action="store_false")
    args = parser.parse_args()
    options = dict(viewpoints=args.viewpoints, resolution=args.resolution)
    print(f"Spearman rho at random surface points against ray-traced AO ({args.rays} "
          f"cosine-weighted rays a side, both sides, no distance limit); {args.viewpoints} views "
          f"at {args.resolution[0]}x{args.resolution[1]}; seconds in brackets (the vertex AO's "
          "a compute, the MeshLab route's a compute and its texmap; xatlas apart)")
    meshes = [(name.split(".")[0], *read_arrays(MODELS / name)) for name in SCANS
              if (MODELS / name).exists() and (not args.only or name.split(".")[0] in args.only)]
    for name, vertices, faces in meshes:
        fidelity(name, vertices, faces, args, options)
    detail(args, options)
    if args.speed and meshes:
        speed(*meshes[0], options)


if __name__ == "__main__":
    main()
