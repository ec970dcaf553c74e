"""A slow, plain numpy rasteriser written from SPEC §2-3 for the tests: one face at a time.

It repeats the kernel's arithmetic in the same order (mesh and cameras moved into the bounding
sphere's frame, float64 projection, rint snapping to 1/256 pixel, int64 edge functions, top-left
rule, a plane of the depth interpolant - affine in z, or in 1/z in perspective - solved in float64
and evaluated in float32, then the lower face index on equal depth), so its counts must equal the
kernel's pixel for pixel.
"""
from __future__ import annotations

import numpy as np

from vbao_mesh.engine.cameras import Cameras

SUBPIXEL = 256
EMPTY = np.iinfo(np.uint64).max


def unit_frame(vertices: np.ndarray, faces: np.ndarray, cameras: Cameras):
    """Used vertices' positions (N, 3), every vertex kept, and the cameras, moved into the
    bounding sphere's frame: x -> (x - c) 2^-e with c the AABB centre of the used vertices and
    2^e the power of two just above the radius (0.5 <= R 2^-e < 1); and the radius there."""
    used = vertices[np.unique(faces)]
    centre = (used.min(axis=0) + used.max(axis=0)) / 2.0
    exponent = np.frexp(np.sqrt(((used - centre) ** 2).sum(axis=1).max()))[1]
    def moved(x):
        return np.ldexp(x - centre, -exponent)
    radius = np.sqrt((moved(used) ** 2).sum(axis=1).max())
    return moved(vertices), Cameras(moved(cameras.eyes), moved(cameras.target), cameras.fovy,
                                    cameras.resolution, cameras.orthographic), radius


def project(vertices: np.ndarray, cameras: Cameras, view: int,
            radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-point screen coordinates (N, 2) int64 and depth interpolants (N,) of one view, for
    vertices and cameras in the unit frame, where the bounding sphere has `radius`.

    Depth is (z - a) b orthographic, (a - z) b / z perspective: a = z_c - 2R, b = 1/(4R), and
    a = z_c + 2R, b = n / (a - n) with n = max(z_c - R, a / 1024), for the centre's z_c."""
    right, up, forward = (frame[view] for frame in cameras.frames())
    scale = cameras.scales()[view]
    width, height = cameras.resolution
    eye = cameras.eyes[view]
    centre_z = -(eye * forward).sum()
    p = vertices - eye
    x = p[:, 0] * right[0] + p[:, 1] * right[1] + p[:, 2] * right[2]
    y = p[:, 0] * up[0] + p[:, 1] * up[1] + p[:, 2] * up[2]
    z = p[:, 0] * forward[0] + p[:, 1] * forward[1] + p[:, 2] * forward[2]
    if cameras.orthographic:
        a, b = centre_z - 2 * radius, 1 / (4 * radius)
        sx, sy, depth = 0.5 * width + scale * x, 0.5 * height - scale * y, (z - a) * b
    else:
        a = max(centre_z + 2 * radius, np.finfo(np.float64).tiny)
        near = max(centre_z - radius, a / 1024)
        b = near / (a - near)
        w = 1.0 / z
        sx, sy, depth = (0.5 * width + scale * (x * w), 0.5 * height - scale * (y * w),
                         (a - z) * b * w)
    fixed = np.stack([np.rint(sx * SUBPIXEL), np.rint(sy * SUBPIXEL)], axis=1).astype(np.int64)
    return fixed, depth


def top_left(dx: int, dy: int) -> bool:
    return dy < 0 or (dy == 0 and dx > 0)


def item_buffer(vertices: np.ndarray, faces: np.ndarray, cameras: Cameras, view: int) -> np.ndarray:
    """Face index seen by each pixel (H, W) int64, -1 for background."""
    width, height = cameras.resolution
    vertices, cameras, radius = unit_frame(vertices, faces, cameras)
    fixed, depth = project(vertices, cameras, view, radius)
    keys = np.full((height, width), EMPTY, dtype=np.uint64)
    px = np.arange(width, dtype=np.int64) * SUBPIXEL + SUBPIXEL // 2
    py = np.arange(height, dtype=np.int64) * SUBPIXEL + SUBPIXEL // 2
    X, Y = np.meshgrid(px, py)
    for o, (ia, ib, ic) in enumerate(faces):
        if not np.cross(vertices[ib] - vertices[ia], vertices[ic] - vertices[ia]).any():
            continue  # zero area in space: covers nothing
        a, b, c = fixed[ia], fixed[ib], fixed[ic]
        area2 = (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])
        if area2 == 0:
            continue
        if area2 < 0:
            b, c, ib, ic, area2 = c, b, ic, ib, -area2
        corners = np.stack([a, b, c])
        # pixels whose centre 256 i + 128 lies within the triangle's fixed-point extent
        x0, y0 = np.maximum(0, -(-(corners.min(axis=0) - SUBPIXEL // 2) // SUBPIXEL))
        x1, y1 = np.minimum([width - 1, height - 1], (corners.max(axis=0) - SUBPIXEL // 2) // SUBPIXEL)
        if x0 > x1 or y0 > y1:
            continue
        window = (slice(y0, y1 + 1), slice(x0, x1 + 1))
        Xw, Yw = X[window], Y[window]
        inside = np.ones_like(Xw, dtype=bool)
        for p, q in ((b, c), (c, a), (a, b)):
            e = (q[0] - p[0]) * (Yw - p[1]) - (q[1] - p[1]) * (Xw - p[0])
            inside &= e >= (0 if top_left(q[0] - p[0], q[1] - p[1]) else 1)
        if not inside.any():
            continue
        da, db, dc = depth[ia], depth[ib], depth[ic]
        dw_dx = (-float(c[1] - b[1]) * da - float(a[1] - c[1]) * db - float(b[1] - a[1]) * dc) \
            / float(area2)
        dw_dy = (float(c[0] - b[0]) * da + float(a[0] - c[0]) * db + float(b[0] - a[0]) * dc) \
            / float(area2)
        rows = np.float32(da) + (Yw[inside] - a[1]).astype(np.float32) * np.float32(dw_dy)
        w = rows + (Xw[inside] - a[0]).astype(np.float32) * np.float32(dw_dx)
        bits = w.view(np.uint32)
        nearness = bits if cameras.orthographic else ~bits  # grows / shrinks with distance
        candidate = (nearness.astype(np.uint64) << np.uint64(32)) | np.uint64(o)
        region = keys[window]
        region[inside] = np.minimum(region[inside], candidate)
    return np.where(keys == EMPTY, -1, (keys & np.uint64(0xFFFFFFFF)).astype(np.int64))


def counts(vertices: np.ndarray, faces: np.ndarray, cameras: Cameras) -> np.ndarray:
    """Pixel counts a(v, o), dense (V, F) int64."""
    result = np.zeros((len(cameras.eyes), len(faces)), dtype=np.int64)
    for view in range(len(cameras.eyes)):
        seen = item_buffer(vertices, faces, cameras, view)
        result[view] = np.bincount(seen[seen >= 0], minlength=len(faces))
    return result
