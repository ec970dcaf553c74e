"""Shading the OpenCL rasteriser's item buffer into RGB pictures, headless (no OpenGL).

Interpolation is perspective-correct: every covered pixel's ray (through its centre, SPEC §2)
is intersected in mesh space with the plane of the face the item buffer names, which gives that
pixel's barycentric weights and its depth along the ray. Colours are linear in [0, 1].
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from PIL import Image

from ..engine.cameras import Cameras
from ..engine.mesh import checked_mesh
from ..engine.raster import item_buffers

BACKGROUND = (0.5, 0.5, 0.5)  # neutral grey, RGB 128
AMBIENT = 0.25                # Lambert floor: shade = AMBIENT + (1 - AMBIENT) |n . ray|
EDGE_ON = 1e-9                # |ray . n| below this (relative) is an edge-on face


@dataclass(frozen=True)
class Fragments:
    """What the pixels of one view see.

    face (H, W) int64, -1 for background. For the P covered pixels, in row-major order:
    corners (P, 3) vertex indices of the pixel's face, weights (P, 3) barycentric weights of
    those corners, depth (P,) distance along the ray from the eye (from the image plane when
    orthographic) in mesh units, rays (P, 3) unit ray directions, normals (P, 3) unit shading
    normals (area-weighted vertex normals, interpolated).
    """

    face: np.ndarray
    corners: np.ndarray
    weights: np.ndarray
    depth: np.ndarray
    rays: np.ndarray
    normals: np.ndarray

    @property
    def covered(self) -> np.ndarray:
        """Mask (H, W) of the pixels some face covers."""
        return self.face >= 0

    def smooth(self, vertex_values: np.ndarray) -> np.ndarray:
        """Vertex values (N, C) interpolated at the covered pixels, (P, C)."""
        return np.einsum("pk,pkc->pc", self.weights, vertex_values[self.corners])

    def flat(self, face_values: np.ndarray) -> np.ndarray:
        """Face values (F, C) at the covered pixels, (P, C)."""
        return face_values[self.face[self.covered]]

    def facing(self) -> np.ndarray:
        """|n . ray| (P,): 1 where the surface faces the camera, 0 edge-on (two-sided)."""
        return np.abs(np.einsum("pc,pc->p", self.normals, self.rays))

    def lambert(self) -> np.ndarray:
        """Two-sided headlight Lambert term (P,): AMBIENT + (1 - AMBIENT) |n . ray|."""
        return AMBIENT + (1.0 - AMBIENT) * self.facing()

    def on_grid(self, values: np.ndarray, fill: float) -> np.ndarray:
        """Values (P, ...) of the covered pixels laid out as (H, W, ...), `fill` elsewhere."""
        grid = np.full(self.face.shape + values.shape[1:], fill, dtype=np.float64)
        grid[self.covered] = values
        return grid

    def image(self, colours: np.ndarray) -> Image.Image:
        """An RGB picture: colours (P, 3) in [0, 1] on the covered pixels, BACKGROUND elsewhere."""
        pixels = np.empty(self.face.shape + (3,))
        pixels[...] = BACKGROUND
        pixels[self.covered] = colours
        return Image.fromarray(to_bytes(pixels), "RGB")


def to_bytes(colours: np.ndarray) -> np.ndarray:
    """Colours in [0, 1] as uint8, rounded to nearest."""
    return np.round(np.clip(colours, 0.0, 1.0) * 255.0).astype(np.uint8)


def grey(values: np.ndarray) -> np.ndarray:
    """Values (n,) in [0, 1] as grey RGB colours (n, 3)."""
    return np.repeat(np.asarray(values, dtype=np.float64)[:, None], 3, axis=1)


def vertex_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit area-weighted vertex normals (N, 3); zero where no face of positive area meets."""
    corners = vertices[faces]
    cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    flat = faces.ravel()
    summed = np.stack([np.bincount(flat, np.repeat(cross[:, axis], 3), len(vertices))
                       for axis in range(3)], axis=1)
    length = np.linalg.norm(summed, axis=1, keepdims=True)
    return np.divide(summed, length, out=np.zeros_like(summed), where=length > 0)


def rasterise(vertices: np.ndarray, faces: np.ndarray, cameras: Cameras, *,
              device: str | None = None) -> list[Fragments]:
    """Fragments of every camera's view of the mesh: vertices (N, 3), faces (F, 3)."""
    vertices, faces = checked_mesh(vertices, faces)
    faces = faces.astype(np.int64)
    buffers = item_buffers(vertices, faces, cameras, device=device)
    normals = vertex_normals(vertices, faces)
    rights, ups, forwards = cameras.frames()
    scales = cameras.scales()
    width, height = cameras.resolution
    views = []
    for face, eye, right, up, forward, scale in zip(buffers, cameras.eyes, rights, ups, forwards,
                                                    scales):
        rows, columns = np.nonzero(face >= 0)
        x = ((columns + 0.5 - width / 2.0) / scale)[:, None]
        y = ((height / 2.0 - rows - 0.5) / scale)[:, None]
        if cameras.orthographic:
            origins = eye + x * right + y * up
            rays = np.broadcast_to(forward, origins.shape)
        else:
            origins = np.broadcast_to(eye, (len(rows), 3))
            rays = forward + x * right + y * up
            rays = rays / np.linalg.norm(rays, axis=1, keepdims=True)
        corners = faces[face[rows, columns]]
        weights, depth, face_normals = _ray_hits(vertices[corners], origins, rays)
        shading = np.einsum("pk,pkc->pc", weights, normals[corners])
        length = np.linalg.norm(shading, axis=1, keepdims=True)
        shading = np.where(length > 0, shading / np.where(length > 0, length, 1.0), face_normals)
        views.append(Fragments(face, corners, weights, depth, np.ascontiguousarray(rays), shading))
    return views


def _ray_hits(triangles: np.ndarray, origins: np.ndarray,
              rays: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Barycentric weights (P, 3), ray depth (P,) and unit face normals (P, 3) where rays
    (P, 3) from origins (P, 3) meet the planes of triangles (P, 3, 3).

    Weights are clipped to the triangle (the rasteriser snaps corners to 1/256 pixel, so a
    pixel centre may sit a hair outside the exact face); an edge-on face gets its centroid.
    """
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    ab, ac, to_origin = b - a, c - a, origins - a
    normal = np.cross(ab, ac)
    area = np.linalg.norm(normal, axis=1)
    p = np.cross(rays, ac)
    q = np.cross(to_origin, ab)
    det = np.einsum("pc,pc->p", ab, p)
    edge_on = np.abs(det) <= EDGE_ON * area
    det = np.where(edge_on, 1.0, det)
    u = np.einsum("pc,pc->p", to_origin, p) / det
    v = np.einsum("pc,pc->p", rays, q) / det
    weights = np.clip(np.stack([1.0 - u - v, u, v], axis=1), 0.0, None)
    weights = np.where(edge_on[:, None], 1.0 / 3.0, weights / weights.sum(axis=1, keepdims=True))
    depth = np.einsum("pkc,pk,pc->p", triangles, weights, rays) - np.einsum("pc,pc->p", origins,
                                                                            rays)
    unit_normal = np.divide(normal, area[:, None], out=np.zeros_like(normal),
                            where=area[:, None] > 0)
    return weights, depth, unit_normal
