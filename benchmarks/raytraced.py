"""Ray-traced ambient occlusion, the reference the benchmarks hold the map against: the paper's
formula (8) per face, cast with Embree through Open3D (the bench environment, made by
`bash .ci/bench-setup`; no test needs it).

`rays` cosine-weighted rays (a Fibonacci spiral of equal-area points on the unit disk lifted to
the hemisphere, turned by a seeded random angle about each face's normal) leave each face's
barycentre, offset along the normal by OFFSET bounding radii, with no distance limit, on both
sides of the face; the side where more rays escape is the face's open side, and the share of
its rays that escape the face's AO. Faces of zero area have no normal and get NaN.

SPEC §5's legibility rule compares vertex AO spreads (IQR and median) with this reference
through the map's 2-98 percentile clip: `meets_legibility_rule`.

Run as a script, it writes a mesh's ray-traced AO as grey vertex colours, for `vbao render`
to draw beside the map (run from the repository root):

    .venv-bench/bin/python benchmarks/raytraced.py MESH OUT.ply [--rays 512] [--smooth 2]

(the face-to-vertex transfer and `--smooth` passes as the map's vertex values take them).
"""
from __future__ import annotations

import argparse

import numpy as np
import open3d
import pymeshlab

from vbao_mesh.engine.cameras import bounding_sphere
from vbao_mesh.engine.occlusion import face_to_vertex, smooth_vertex_values
from vbao_mesh.meshlab.meshfile import read_arrays

OFFSET = 1e-5  # bounding radii: how far along the normal the rays start
CHUNK_RAYS = 1 << 22  # rays cast at a time (100 MiB of float32 rays)
IQR_MARGIN, MEDIAN_MARGIN = 0.05, 0.25  # SPEC §5: the default map against the reference


def cosine_directions(rays: int) -> np.ndarray:
    """(rays, 3) unit directions about +z, cosine-weighted: a Fibonacci spiral of equal-area
    points on the unit disk, lifted to the hemisphere (Malley's method)."""
    i = np.arange(rays) + 0.5
    radius = np.sqrt(i / rays)
    angle = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([radius * np.cos(angle), radius * np.sin(angle),
                     np.sqrt(1.0 - radius * radius)], axis=1)


def ray_traced_ao(vertices: np.ndarray, faces: np.ndarray, rays: int,
                  seed: int = 0) -> np.ndarray:
    """Formula (8) per face (F,) in [0, 1], 1 open: the share of `rays` cosine-weighted rays
    from the barycentre that escape to infinity, on the face's more open side; NaN for faces of
    zero area. Cast in the unit frame of the bounding sphere (float64 moved, then float32)."""
    centre, radius = bounding_sphere(vertices, faces)
    unit = (vertices - centre) / radius
    corners = unit[faces]
    normal = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normal, axis=1)
    flat = length == 0
    normal = normal / np.where(flat, 1.0, length)[:, None]
    helper = np.where((np.abs(normal[:, 0]) > 0.9)[:, None], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0])
    tangent = np.cross(normal, helper)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1), 1e-300)[:, None]
    bitangent = np.cross(normal, tangent)
    turn = np.random.default_rng(seed).uniform(0.0, 2.0 * np.pi, len(faces))
    tangent, bitangent = (np.cos(turn)[:, None] * tangent + np.sin(turn)[:, None] * bitangent,
                          np.cos(turn)[:, None] * bitangent - np.sin(turn)[:, None] * tangent)
    local = cosine_directions(rays)
    scene = open3d.t.geometry.RaycastingScene()
    scene.add_triangles(open3d.core.Tensor(unit.astype(np.float32)),
                        open3d.core.Tensor(faces.astype(np.uint32)))
    centroid = corners.mean(axis=1)
    escaped = np.zeros((2, len(faces)))
    per_chunk = max(1, CHUNK_RAYS // rays)
    for first in range(0, len(faces), per_chunk):
        part = slice(first, first + per_chunk)
        for side, sign in enumerate((1.0, -1.0)):
            n = sign * normal[part]
            directions = (local[None, :, 0:1] * tangent[part, None, :]
                          + local[None, :, 1:2] * bitangent[part, None, :]
                          + local[None, :, 2:3] * n[:, None, :])
            origins = np.broadcast_to((centroid[part] + OFFSET * n)[:, None, :], directions.shape)
            cast = np.concatenate([origins, directions], axis=-1).reshape(-1, 6)
            hit = scene.test_occlusions(open3d.core.Tensor(cast.astype(np.float32))).numpy()
            escaped[side, part] = 1.0 - hit.reshape(-1, rays).mean(axis=1)
    ao = escaped.max(axis=0)
    ao[flat] = np.nan
    return ao


def meets_legibility_rule(iqr: float, median: float, reference_iqr: float,
                          reference_median: float) -> bool:
    """SPEC §5: the map's vertex IQR is at least the reference's minus IQR_MARGIN and its median
    at least the reference's minus MEDIAN_MARGIN (the reference through the same clip)."""
    return iqr >= reference_iqr - IQR_MARGIN and median >= reference_median - MEDIAN_MARGIN


def main() -> None:
    parser = argparse.ArgumentParser(description="a mesh's ray-traced AO as grey vertex colours")
    parser.add_argument("mesh")
    parser.add_argument("output", metavar="OUT.ply")
    parser.add_argument("--rays", type=int, default=512)
    parser.add_argument("--smooth", type=int, default=2)
    args = parser.parse_args()
    vertices, faces = read_arrays(args.mesh)
    ao = ray_traced_ao(vertices, faces, args.rays)
    faced = np.isfinite(ao)  # faces of zero area have no AO and take no part, as unseen ones
    vertex = smooth_vertex_values(faces, face_to_vertex(vertices, faces, np.nan_to_num(ao), faced),
                                  args.smooth, faced)
    grey = np.repeat(np.floor(vertex * 255.0)[:, None] / 255.0, 3, axis=1)
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces.astype(np.int32),
                                    v_color_matrix=np.hstack([grey, np.ones((len(grey), 1))])))
    meshset.save_current_mesh(args.output)


if __name__ == "__main__":
    main()
