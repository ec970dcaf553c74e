"""A slow numpy reference of the texel channel, written from docs/conventions.md §8 alone, one
texel and one view at a time, for the tests: it shares no code with vbao_mesh.engine.texels.

The depth each pixel resolved comes from tests/reference.py's rasteriser (exact, pixel for pixel
the kernel's keys). The rest is done here by other arithmetic than the kernel's: the ray
through the texel's pixel centre is cast from the eye in the bounding sphere's frame and met
with the plane through the texel's face's three corners.
"""
from __future__ import annotations

import numpy as np

import reference


def depth_constant(views: reference.Views, view: int, radius: float) -> tuple[float, float]:
    """(a, b) of §3's depth interpolant for one view in the unit frame, the sphere's radius."""
    eye = views.eyes[view]
    forward = reference.look_at(eye, views.target)[2]
    centre_z = -float(eye @ forward)
    if views.orthographic:
        return centre_z - 2 * radius, 1 / (4 * radius)
    a = centre_z + 2 * radius
    near = max(centre_z - radius, a / 1024)
    return a, near / (a - near)


def resolved_depth(key: np.uint64, a: float, b: float, orthographic: bool) -> float:
    """The view depth z a pixel's key holds: z = a b / (d + b) perspective, d / b + a
    orthographic, d the float32 interpolant in the key's upper half (inverted in perspective)."""
    nearness = np.uint32(int(key) >> 32)
    d = float((nearness if orthographic else ~nearness).view(np.float32))
    return d / b + a if orthographic else a * b / (d + b)


def unit_normal(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> np.ndarray:
    normal = np.cross(B - A, C - A)
    return normal / np.linalg.norm(normal)


def ray_depth(normal: np.ndarray, anchor: np.ndarray, origin: np.ndarray,
              direction: np.ndarray) -> float:
    """The view depth where the ray origin + s direction (direction's view-axis component 1)
    meets the plane through `anchor` with `normal`: inf or NaN where it runs along it."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return float(np.float64(normal @ (anchor - origin)) / np.float64(normal @ direction))


def texel_terms(vertices, faces, texel_faces, barycentrics, cameras, view_terms
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Per texel (T,): U = sum_v t(v) g, W = sum_v t(v) g (log2 g - log2 a_v) over the views
    where it is visible, the smallest relative margin of any of its visibility decisions (how
    far its plane's depth was from the tolerance's edge), and (T, 4) formula (8)'s sums with
    d = n_t . e_v (e_v the unit vector from x_t to the eye, u_v orthographic): sum |d| vis and
    sum |d| over the views with d > 0 (the normal's side), then over those with d < 0, every
    view counted (one that sees nothing, or where x_t falls off the image, with vis 0).
    view_terms (V, 2): t(v) and log2 a_v; barycentrics (T, 3) on the faces texel_faces (T,)."""
    views = reference.as_views(cameras)
    moved, frame_views, radius = reference.unit_frame(np.asarray(vertices, np.float64),
                                                      np.asarray(faces), views)
    corners = moved[np.asarray(faces)[texel_faces]]                     # (T, 3, 3)
    points = np.einsum("tk,tkc->tc", barycentrics, corners)
    u = np.zeros(len(points))
    w = np.zeros(len(points))
    sides = np.zeros((len(points), 4))
    margin = np.full(len(points), np.inf)
    for v in range(len(views.eyes)):
        weight, log_a_v = view_terms[v]
        keys = reference.rasterise(vertices, faces, views, v)[0] if weight != 0 else None
        scale = reference.pixels_per_unit(frame_views, v)
        eye = frame_views.eyes[v]
        forward = reference.look_at(eye, frame_views.target)[2]
        for t, (x, (A, B, C)) in enumerate(zip(points, corners)):
            normal = unit_normal(A, B, C)
            toward = -forward if views.orthographic else (eye - x) / np.linalg.norm(eye - x)
            facing = float(normal @ toward)
            seen = False
            if keys is not None:     # a view that sees nothing: vis 0
                seen, decided = visible_in_view(x, normal, A, keys, moved, np.asarray(faces),
                                                frame_views, v, radius)
                margin[t] = min(margin[t], decided)
            if facing != 0:
                side = 0 if facing > 0 else 2
                sides[t, side] += abs(facing) * seen
                sides[t, side + 1] += abs(facing)
            if not seen:
                continue
            if views.orthographic:
                g = abs(float(normal @ forward)) * scale ** 2
            else:
                r = float(np.linalg.norm(eye - x))
                z = float((x - eye) @ forward)
                g = abs(float(normal @ (eye - x))) / r * scale ** 2 * r / z ** 3
            if g > 0:
                u[t] += weight * g
                w[t] += weight * g * (np.log2(g) - log_a_v)
    return u, w, margin, sides


def visible_in_view(x, normal, A, keys, moved, faces, views, v, radius) -> tuple[bool, float]:
    """vis_v(t) of the point x on the plane through A with `normal` (the texel's face), in
    view v of `views` (the unit frame's) whose rasterised keys are `keys`, and the smallest
    relative margin of the decisions it made (inf where it made none): a projection off the
    image is not visible, one over the background is; else tests (a) and (b)."""
    width, height = views.resolution
    scale = reference.pixels_per_unit(views, v)
    a, b = depth_constant(views, v, radius)
    eye = views.eyes[v]
    right, up, forward = reference.look_at(eye, views.target)
    sx, sy, z = (value[0] for value in reference.screen(x[None], views, v))
    if not (z > 0 and 0 <= sx < width and 0 <= sy < height):
        return False, np.inf
    i, j = int(np.floor(sx)), int(np.floor(sy))
    if keys[j, i] == reference.EMPTY:
        return True, np.inf
    # (a): the plane of the texel's face on the ray through P's centre, against the depth P
    # resolved
    cx = (i + 0.5 - width / 2) / scale
    cy = (height / 2 - (j + 0.5)) / scale
    if views.orthographic:
        origin, direction = eye + cx * right + cy * up, forward
    else:
        origin, direction = eye, forward + cx * right + cy * up
    z_f = ray_depth(normal, A, origin, direction)
    z_s = resolved_depth(keys[j, i], a, b, views.orthographic)
    # (b): the texel against the plane of the face P resolved, on its own ray
    A_p, B_p, C_p = moved[faces[int(keys[j, i]) & 0xFFFFFFFF]]
    if views.orthographic:
        z_p = z + ray_depth(unit_normal(A_p, B_p, C_p), A_p, x, forward)
    else:
        z_p = ray_depth(unit_normal(A_p, B_p, C_p), A_p, eye, (x - eye) / z)
    tests, margin = [], np.inf
    for near, far in ((z_s, z_f), (z_p, z)):
        limit = near + 1 / scale if views.orthographic else near * (1 + 1 / scale)
        in_front = views.orthographic or (far > 0 and near > 0)
        tests.append(bool(in_front and far <= limit))   # NaN: not visible
        if np.isfinite(far) and np.isfinite(limit) and in_front:
            margin = min(margin, abs(limit - far) / z_s)
    return all(tests), margin
