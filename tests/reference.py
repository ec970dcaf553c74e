"""A slow, plain numpy rasteriser written from docs/conventions.md §2-3 for the tests: one face
at a time, sharing no code with the engine (vbao_mesh.engine.cameras or .raster).

Cameras (§2) are derived here from the rules alone: the bounding sphere, the eyes e = c + k R u,
the look-at frame with its up-hint rule near the poles, the vertical field of view 2 asin(1/k)
(perspective) or the half-height R (orthographic), and pixel centres at (i + 0.5, j + 0.5).

Coverage (§3) follows the documented arithmetic, so its counts must equal the kernel's pixel for
pixel: mesh and cameras moved into the bounding sphere's frame (x -> (x - c) 2^-e), float64
projection, rint snapping to 1/256 pixel, int64 edge functions, top-left rule, a plane of the
documented depth interpolant (affine in z, or in 1/z in perspective) solved in float64 and
evaluated in float32, then the lower face index on equal depth. With sub-pixel faces, a face under
4 pixels on the grid counts its area times the share of the pixel centres it holds that it won,
or, holding none, its area where §3's visibility tests pass (at its centroid's pixel, and
against the planes of the faces seen at the four pixel centres around its centroid whose depth
runs against its own), in the same arithmetic.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SUBPIXEL = 256
EMPTY = np.iinfo(np.uint64).max
AREA2_UNITS = 2 * SUBPIXEL**2  # twice the area on the grid, per pixel of area
AREA_COUNTED = 4 * AREA2_UNITS  # faces under 4 pixels count their visible area
POLE_COSINE = 0.99  # |d . Y| above which the up hint is +Z


@dataclass(frozen=True)
class Views:
    """Cameras as plain data: eyes (V, 3) looking at target (3,), vertical field of view fovy
    (radians), resolution (W, H) in pixels. Orthographic views have an image half-height of
    `half_height` mesh units, or |e - target| sin(fovy / 2) where it is None (the engine API's
    rule for explicit eyes, which is R for the cameras around a mesh)."""

    eyes: np.ndarray
    target: np.ndarray
    fovy: float
    resolution: tuple[int, int]
    orthographic: bool = False
    half_height: float | None = None


def bounding_sphere(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, float]:
    """§2: c = centre of the AABB of the vertices that faces use, R = max |x - c| over them."""
    used = vertices[np.unique(faces)]
    centre = (used.min(axis=0) + used.max(axis=0)) / 2.0
    return centre, float(np.linalg.norm(used - centre, axis=1).max())


def views_around(vertices: np.ndarray, faces: np.ndarray, directions: np.ndarray,
                 distance: float, resolution: tuple[int, int], orthographic: bool = False
                 ) -> Views:
    """§2: eyes e_v = c + k R u_v for unit directions u_v (V, 3), fovy = 2 asin(1/k), and for
    orthographic views a half-height of R."""
    centre, radius = bounding_sphere(vertices, faces)
    eyes = np.array([centre + distance * radius * np.asarray(u, dtype=np.float64)
                     for u in directions])
    return Views(eyes, centre, 2.0 * np.arcsin(1.0 / distance), tuple(resolution), orthographic,
                 radius if orthographic else None)


def look_at(eye: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """§2: forward d = (c - e)/|c - e|; up hint +Y, or +Z when |d . Y| > 0.99;
    right = normalize(d x hint); image up = right x d. Three unit 3-vectors."""
    forward = (target - eye) / np.linalg.norm(target - eye)
    hint = np.array([0.0, 0.0, 1.0]) if abs(forward[1]) > POLE_COSINE else np.array([0.0, 1.0, 0.0])
    right = np.cross(forward, hint)
    right = right / np.linalg.norm(right)
    return right, np.cross(right, forward), forward


def pixels_per_unit(views: Views, view: int) -> float:
    """Pixels per unit of x/z in perspective (the image's H rows span the vertical field of
    view: H/2 = f tan(fovy/2)), or per unit of x orthographic (H/2 pixels span the half-height)."""
    height = views.resolution[1]
    if views.orthographic:
        half = views.half_height
        if half is None:
            half = np.linalg.norm(views.eyes[view] - views.target) * np.sin(views.fovy / 2.0)
        return height / 2.0 / half
    return height / 2.0 / np.tan(views.fovy / 2.0)


def as_views(cameras) -> Views:
    """The reference's own Views from anything with eyes, target, fovy, resolution and
    orthographic (the engine's Cameras as data: none of its methods is used)."""
    if isinstance(cameras, Views):
        return cameras
    return Views(np.atleast_2d(np.asarray(cameras.eyes, dtype=np.float64)),
                 np.asarray(cameras.target, dtype=np.float64), float(cameras.fovy),
                 tuple(cameras.resolution), bool(cameras.orthographic))


def screen(points: np.ndarray, cameras, view: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Screen positions sx, sy (N,) in pixels (x from the left edge, y from the top edge) and
    depths z (N,) along the view direction of points (N, 3), in float64."""
    views = as_views(cameras)
    eye = views.eyes[view]
    right, up, forward = look_at(eye, views.target)
    scale = pixels_per_unit(views, view)
    width, height = views.resolution
    p = np.asarray(points, dtype=np.float64) - eye
    x = p[:, 0] * right[0] + p[:, 1] * right[1] + p[:, 2] * right[2]
    y = p[:, 0] * up[0] + p[:, 1] * up[1] + p[:, 2] * up[2]
    z = p[:, 0] * forward[0] + p[:, 1] * forward[1] + p[:, 2] * forward[2]
    w = np.ones_like(z) if views.orthographic else 1.0 / z
    return 0.5 * width + scale * (x * w), 0.5 * height - scale * (y * w), z


def unit_frame(vertices: np.ndarray, faces: np.ndarray, views: Views
               ) -> tuple[np.ndarray, Views, float]:
    """§3: vertices (N, 3) and views moved into the bounding sphere's frame, x -> (x - c) 2^-e
    with 2^e the power of two just above R (0.5 <= R 2^-e < 1), and R there: the largest
    |x| over the used vertices in that frame."""
    centre, radius = bounding_sphere(vertices, faces)
    exponent = int(np.frexp(radius)[1])

    def moved(x: np.ndarray) -> np.ndarray:
        return np.ldexp(np.asarray(x, dtype=np.float64) - centre, -exponent)

    half = None if views.half_height is None else float(np.ldexp(views.half_height, -exponent))
    frame_views = Views(moved(views.eyes), moved(views.target), views.fovy, views.resolution,
                        views.orthographic, half)
    used = moved(vertices[np.unique(faces)])
    return moved(vertices), frame_views, float(np.linalg.norm(used, axis=1).max())


def project(vertices: np.ndarray, views: Views, view: int,
            radius: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Fixed-point screen coordinates (N, 2) int64, depth interpolants (N,) and the constant b
    of one view, for vertices and views in the unit frame, where the bounding sphere (at the
    origin) has `radius`.

    §3's depth: with the centre's view depth z_c, (z - a) b orthographic, a = z_c - 2R,
    b = 1/(4R); (a - z) b / z perspective, a = z_c + 2R, b = n/(a - n), n = max(z_c - R, a/1024).
    """
    sx, sy, z = screen(vertices, views, view)
    eye = views.eyes[view]
    forward = look_at(eye, views.target)[2]
    centre_z = -(eye[0] * forward[0] + eye[1] * forward[1] + eye[2] * forward[2])
    if views.orthographic:
        a, b = centre_z - 2 * radius, 1 / (4 * radius)
        depth = (z - a) * b
    else:
        a = max(centre_z + 2 * radius, np.finfo(np.float64).tiny)
        near = max(centre_z - radius, a / 1024)
        b = near / (a - near)
        depth = (a - z) * b * (1.0 / z)
    fixed = np.stack([np.rint(sx * SUBPIXEL), np.rint(sy * SUBPIXEL)], axis=1).astype(np.int64)
    return fixed, depth, b


def top_left(dx: int, dy: int) -> bool:
    return dy < 0 or (dy == 0 and dx > 0)


def item_buffer(vertices: np.ndarray, faces: np.ndarray, cameras, view: int) -> np.ndarray:
    """Face index seen by each pixel (H, W) int64, -1 for background."""
    return faces_seen(rasterise(vertices, faces, cameras, view)[0])


def faces_seen(keys: np.ndarray) -> np.ndarray:
    """The face index in each (depth, face) key, -1 where empty."""
    return np.where(keys == EMPTY, -1, (keys & np.uint64(0xFFFFFFFF)).astype(np.int64))


def plane_depth(da, dw_dx, dw_dy, a, X, Y):
    """The depth plane at fixed-point (X, Y) in float32, as the kernel evaluates it."""
    rows = np.float32(da) + np.asarray(Y - a[1]).astype(np.float32) * np.float32(dw_dy)
    return rows + np.asarray(X - a[0]).astype(np.float32) * np.float32(dw_dx)


def rasterise(vertices: np.ndarray, faces: np.ndarray, cameras, view: int):
    """The view's (depth, face) keys (H, W) uint64; its small faces, those under 4 pixels on the
    grid, as (face, pixel centres of the image the triangle holds, twice its area on the grid,
    and for one that holds none the centroid's pixel x, y, on the image or None, and the depth
    at that pixel's centre); its pixels per unit and depth constant b; and the projected
    vertices, fixed-point screen positions (N, 2) int64 and depth interpolants (N,)."""
    views = as_views(cameras)
    width, height = views.resolution
    vertices, views, radius = unit_frame(vertices, faces, views)  # all float work in the frame
    fixed, depth, depth_b = project(vertices, views, view, radius)
    keys = np.full((height, width), EMPTY, dtype=np.uint64)
    px = np.arange(width, dtype=np.int64) * SUBPIXEL + SUBPIXEL // 2
    py = np.arange(height, dtype=np.int64) * SUBPIXEL + SUBPIXEL // 2
    X, Y = np.meshgrid(px, py)
    # each face's cross product of its edges in space, the same float64 products per face as
    # one face's np.cross, taken for all faces at once: zero area in space covers nothing
    spans_area = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]],
                          vertices[faces[:, 2]] - vertices[faces[:, 0]]).any(axis=1)
    small = []
    for o, (ia, ib, ic) in enumerate(faces):
        if not spans_area[o]:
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
        x1, y1 = np.minimum([width - 1, height - 1],
                            (corners.max(axis=0) - SUBPIXEL // 2) // SUBPIXEL)
        window = (slice(y0, y1 + 1), slice(x0, x1 + 1))
        Xw, Yw = X[window], Y[window]
        inside = np.ones_like(Xw, dtype=bool)
        for p, q in ((b, c), (c, a), (a, b)):
            e = (q[0] - p[0]) * (Yw - p[1]) - (q[1] - p[1]) * (Xw - p[0])
            inside &= e >= (0 if top_left(q[0] - p[0], q[1] - p[1]) else 1)
        da, db, dc = depth[ia], depth[ib], depth[ic]
        dw_dx = (-float(c[1] - b[1]) * da - float(a[1] - c[1]) * db - float(b[1] - a[1]) * dc) \
            / float(area2)
        dw_dy = (float(c[0] - b[0]) * da + float(a[0] - c[0]) * db + float(b[0] - a[0]) * dc) \
            / float(area2)
        held = int(inside.sum())
        if area2 < AREA_COUNTED:
            centroid, w = None, None
            cx, cy = (a + b + c) // (3 * SUBPIXEL)  # the pixel holding the centroid
            if held == 0 and 0 <= cx < width and 0 <= cy < height:
                centroid = (cx, cy)
                w = float(plane_depth(da, dw_dx, dw_dy, a, cx * SUBPIXEL + SUBPIXEL // 2,
                                      cy * SUBPIXEL + SUBPIXEL // 2))
            small.append((o, held, int(area2), centroid, w))
        if held == 0:
            continue
        w = plane_depth(da, dw_dx, dw_dy, a, Xw[inside], Yw[inside])
        bits = w.view(np.uint32)
        nearness = bits if views.orthographic else ~bits  # grows / shrinks with distance
        candidate = (nearness.astype(np.uint64) << np.uint64(32)) | np.uint64(o)
        region = keys[window]
        region[inside] = np.minimum(region[inside], candidate)
    return keys, small, pixels_per_unit(views, view), depth_b, (fixed, depth)


def visible(key: np.uint64, depth: float, scale: float, b: float, orthographic: bool) -> bool:
    """§3's test for a face that covered no pixel centre, at its centroid's pixel P: its z at
    P's centre is at most one pixel's footprint behind the z that pixel resolved (z / scale in
    perspective, 1 / scale orthographic), written in the depth interpolants d with the view's
    constant b: z = a b / (d + b) in perspective, z = d / b + a orthographic."""
    if key == EMPTY:
        return True
    nearness = np.uint32(int(key) >> 32)
    resolved = float((nearness if orthographic else ~nearness).view(np.float32))
    return not behind(depth, resolved, scale, b, orthographic) > 0.0


def behind(depth: float, surface: float, scale: float, b: float, orthographic: bool) -> float:
    """How far the depth interpolant `depth` lies behind `surface` beyond one pixel's
    footprint (positive: further), in the arithmetic of §3's tests: depth - (surface + b/s)
    orthographic, (surface + b) - (depth + b)(1 + 1/s) in perspective."""
    if orthographic:
        return depth - (surface + b / scale)
    return (surface + b) - (depth + b) * (1.0 + 1.0 / scale)


def under_the_cell(keys: np.ndarray, faces: np.ndarray, projected, corners: tuple,
                   scale: float, b: float, orthographic: bool) -> bool:
    """§3's second test for a face that holds no pixel centre, the corners of a face of the
    mesh: its centroid C (the mean of its snapped corners) lies in a cell of the lattice of
    pixel centres; it is hidden when, at one of the cell's four centres on the image that sees
    a face q, the face's own depth at C (the mean of its corners' interpolants) lies `behind`
    q's plane at C (through q's snapped corners' interpolants) while the two planes' depth
    gradients on screen point against each other (dot product < 0). True where it is hidden."""
    fixed, depth = projected
    height, width = keys.shape
    sx, sy = (int(v) for v in fixed[list(corners)].sum(axis=0))   # 3 C in 1/256 pixel
    ia, ib, ic = corners
    own = (depth[ia] + depth[ib]) + depth[ic]
    own = own / 3.0
    own_slope = plane_gradient(fixed[list(corners)], depth[list(corners)])
    x0 = (sx + 3 * SUBPIXEL // 2) // (3 * SUBPIXEL) - 1      # the centres at or left of C
    y0 = (sy + 3 * SUBPIXEL // 2) // (3 * SUBPIXEL) - 1
    for y in (y0, y0 + 1):
        for x in (x0, x0 + 1):
            if not (0 <= x < width and 0 <= y < height) or keys[y, x] == EMPTY:
                continue
            q = faces[int(keys[y, x]) & 0xFFFFFFFF]
            at_c = plane_at(fixed[q], depth[q], sx, sy)
            slope = plane_gradient(fixed[q], depth[q])
            if (behind(own, at_c, scale, b, orthographic) > 0.0
                    and own_slope[0] * slope[0] + own_slope[1] * slope[1] < 0.0):
                return True
    return False


def plane_at(corners: np.ndarray, depths: np.ndarray, sx: int, sy: int) -> float:
    """The plane through a face's snapped corners (3, 2) int64 and depth interpolants (3,) at
    the point (sx, sy) / 3 in 1/256 pixel, from its barycentric weights (integer edge
    functions at 3x scale, exact in int64), in float64 in the kernel's order of operations."""
    (ax, ay), (bx, by), (cx, cy) = (tuple(int(v) for v in p) for p in corners)
    da, db, dc = (float(d) for d in depths)
    area2 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
    wa = (3 * cx - 3 * bx) * (sy - 3 * by) - (3 * cy - 3 * by) * (sx - 3 * bx)
    wb = (3 * ax - 3 * cx) * (sy - 3 * cy) - (3 * ay - 3 * cy) * (sx - 3 * cx)
    wc = (3 * bx - 3 * ax) * (sy - 3 * ay) - (3 * by - 3 * ay) * (sx - 3 * ax)
    return ((float(wa) * da + float(wb) * db) + float(wc) * dc) / float(9 * area2)


def plane_gradient(corners: np.ndarray, depths: np.ndarray) -> tuple[float, float]:
    """The depth gradient (per 1/256 pixel, x and y) of the plane through snapped corners
    (3, 2) and depth interpolants (3,), in float64 in the kernel's order of operations."""
    (ax, ay), (bx, by), (cx, cy) = (tuple(int(v) for v in p) for p in corners)
    da, db, dc = (float(d) for d in depths)
    area2 = float((bx - ax) * (cy - ay) - (by - ay) * (cx - ax))
    gx = (float(by - cy) * da + float(cy - ay) * db) + float(ay - by) * dc
    gy = (float(cx - bx) * da + float(ax - cx) * db) + float(bx - ax) * dc
    return gx / area2, gy / area2


def counts(vertices: np.ndarray, faces: np.ndarray, cameras, subpixel: bool = False
           ) -> np.ndarray:
    """Counts a(v, o), dense (V, F): pixel counts (int64) or, with `subpixel`, float64 where
    each face under 4 pixels on the grid counts its visible area instead: area x won / held
    (pixel centres of the image it wins and holds), rounded up to a multiple of 2^-17 pixel;
    holding none, its area where it is `visible` at its centroid's pixel and not
    `under_the_cell`, else 0."""
    views = as_views(cameras)
    result = np.zeros((len(views.eyes), len(faces)), np.float64 if subpixel else np.int64)
    for view in range(len(views.eyes)):
        keys, small, scale, b, projected = rasterise(vertices, faces, views, view)
        seen = faces_seen(keys)
        result[view] = np.bincount(seen[seen >= 0], minlength=len(faces))
        for o, held, area2, centroid, depth in small if subpixel else ():
            if held > 0:
                won = int(result[view, o])
                share = -(-area2 * won // held)     # area2 x won / held, rounded up
            else:
                share = area2 if centroid is not None and visible(
                    keys[centroid[1], centroid[0]], depth, scale, b, views.orthographic
                ) and not under_the_cell(keys, faces, projected, faces[o], scale, b,
                                         views.orthographic) else 0
            result[view, o] = share / AREA2_UNITS
    return result
