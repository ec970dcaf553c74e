"""Small meshes with known properties, built in code."""
from __future__ import annotations

import numpy as np

from vbao_mesh.engine import sphere


def cube(size: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Closed axis-aligned cube of edge `size` centred at the origin, two triangles a side.

    Faces 2s and 2s+1 make side s, in the order -x, +x, -y, +y, -z, +z.
    """
    h = size / 2.0
    vertices = np.array([[x, y, z] for x in (-h, h) for y in (-h, h) for z in (-h, h)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [tri for a, b, c, d in quads for tri in ((a, b, c), (a, c, d))]
    return vertices, np.array(faces)


def icosphere(level: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Closed unit sphere from the subdivided icosahedron: a convex mesh."""
    points, faces = sphere.icosphere(level)
    return points.copy(), faces.copy()


def planar_grid(n: int = 6, jitter: float = 0.3, seed: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """A flat unit square in z = 0 cut into 2 n^2 triangles with jittered inner vertices."""
    rng = np.random.default_rng(seed)
    u = np.linspace(-0.5, 0.5, n + 1)
    x, y = np.meshgrid(u, u)
    inner = (np.abs(x) < 0.5) & (np.abs(y) < 0.5)
    step = 1.0 / n
    x = x + inner * rng.uniform(-jitter, jitter, x.shape) * step
    y = y + inner * rng.uniform(-jitter, jitter, y.shape) * step
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    index = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = index[:-1, :-1], index[:-1, 1:], index[1:, 1:], index[1:, :-1]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return vertices, faces


def triangle_soup(n: int = 40, seed: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """`n` random, overlapping, interpenetrating triangles in the unit ball."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-0.6, 0.6, (n, 1, 3))
    vertices = (centres + rng.normal(0, 0.25, (n, 3, 3))).reshape(-1, 3)
    return vertices, np.arange(3 * n).reshape(n, 3)


def tiled_cube(n: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """Closed cube of edge 1 centred at the origin, each side an n x n grid of quads (2 triangles
    each), with shared vertices along the creases. Faces 2 n^2 s .. 2 n^2 (s + 1) - 1 make side s,
    in the order -x, +x, -y, +y, -z, +z; `tiled_cube_crease_faces` marks those on a crease."""
    u = np.linspace(-0.5, 0.5, n + 1)
    a, b = (g.ravel() for g in np.meshgrid(u, u, indexing="ij"))
    index = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    quads = np.stack([index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]],
                     axis=-1).reshape(-1, 4)
    grid = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    points, faces = [], []
    for axis in range(3):
        for sign in (-0.5, 0.5):
            side = np.empty((len(a), 3))
            side[:, axis] = sign
            side[:, [k for k in range(3) if k != axis]] = np.stack([a, b], axis=1)
            faces.append(grid + sum(len(p) for p in points))
            points.append(side)
    vertices, inverse = np.unique(np.round(np.concatenate(points), 12), axis=0,
                                  return_inverse=True)
    return vertices, inverse.ravel()[np.concatenate(faces)]


def tiled_cube_crease_faces(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mask (F,) of the faces of `tiled_cube` with an edge on one of the cube's 12 creases."""
    corners = vertices[faces]
    midpoints = (corners + np.roll(corners, -1, axis=1)) / 2.0  # (F, 3 edges, 3)
    return ((np.abs(midpoints) == 0.5).sum(axis=2) >= 2).any(axis=1)


def box_with_hidden_plate(plate: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """A cube of edge 2 open at the top (+y side removed: faces 0-9 are the walls and floor) with
    a square plate of edge `plate` floating just above the floor (faces 10-11): only views from
    above, looking in through the opening, see the plate."""
    vertices, faces = cube(2.0)
    h = plate / 2.0
    corners = np.array([[-h, -0.9, -h], [h, -0.9, -h], [h, -0.9, h], [-h, -0.9, h]])
    box = faces[np.r_[0:6, 8:12]]
    return np.vstack([vertices, corners]), np.vstack([box, [[8, 9, 10], [8, 10, 11]]])


def nested_cubes() -> tuple[np.ndarray, np.ndarray]:
    """A closed cube of edge 2 around a cube of edge 0.5 (faces 12-23) that no view can see."""
    (outer, outer_faces), (inner, inner_faces) = cube(2.0), cube(0.5)
    return np.vstack([outer, inner]), np.vstack([outer_faces, inner_faces + len(outer)])


def dented_sphere(level: int = 4, radius: float = 0.3,
                  depth: float = 0.15) -> tuple[np.ndarray, np.ndarray]:
    """The unit icosphere with one small smooth dent: the points within `radius` (chord) of +z
    pushed in by up to `depth`, a cosine bump. Nearly convex: it should read as open."""
    vertices, faces = icosphere(level)
    distance = np.linalg.norm(vertices - [0.0, 0.0, 1.0], axis=1)
    push = depth * 0.5 * (1 + np.cos(np.pi * np.minimum(distance / radius, 1.0)))
    return vertices * (1 - push)[:, None], faces


def heightfield(heights: np.ndarray, base: float = -1.0) -> tuple[np.ndarray, np.ndarray]:
    """A closed solid over [-1, 1]^2: its top z = heights (n+1, n+1) on a regular grid, four
    walls down to z = base and a flat bottom, each grid cell two triangles."""
    n = heights.shape[0] - 1
    u = np.linspace(-1.0, 1.0, n + 1)
    x, y = np.meshgrid(u, u, indexing="ij")
    index = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    ring = np.concatenate([index[:-1, 0], index[-1, :-1], index[:0:-1, -1], index[0, :0:-1]])
    top = np.stack([x.ravel(), y.ravel(), heights.ravel()], axis=1)
    bottom = np.stack([x.ravel()[ring], y.ravel()[ring], np.full(len(ring), base)], axis=1)
    below = np.arange(len(ring)) + len(top)
    a, b, c, d = index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]
    faces = [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
    nxt, under_next = np.roll(ring, -1), np.roll(below, -1)
    faces += [np.stack([ring, under_next, nxt], 1), np.stack([ring, below, under_next], 1)]
    centre = len(top) + len(ring)
    faces.append(np.stack([below, np.full(len(ring), centre), under_next], 1))
    vertices = np.vstack([top, bottom, [[0.0, 0.0, base]]])
    return vertices, np.concatenate(faces)


def slotted_box(n: int = 40, width: float = 0.2,
                depth: float = 1.4) -> tuple[np.ndarray, np.ndarray]:
    """A box over [-1, 1]^2, top at z = 0.5, with a straight slot |x| < width / 2 cut `depth`
    deep across it. top_and_slot_masks tells the slot's floor from the top."""
    u = np.linspace(-1.0, 1.0, n + 1)
    x, _ = np.meshgrid(u, u, indexing="ij")
    heights = np.where(np.abs(x) < width / 2 + 1e-9, 0.5 - depth, 0.5)
    return heightfield(heights, base=-1.0)


def torus(major: float = 1.0, minor: float = 0.45, n: int = 64,
          m: int = 32) -> tuple[np.ndarray, np.ndarray]:
    """A closed torus about the z axis, n x m quads: the inner ring (distance from the axis
    < major) faces the hole and is concave; the outer ring is convex."""
    theta, phi = np.meshgrid(np.arange(n) * 2 * np.pi / n, np.arange(m) * 2 * np.pi / m,
                             indexing="ij")
    ring = major + minor * np.cos(phi)
    vertices = np.stack([ring * np.cos(theta), ring * np.sin(theta), minor * np.sin(phi)],
                        axis=-1).reshape(-1, 3)
    index = np.arange(n * m).reshape(n, m)
    a, b = index, np.roll(index, -1, axis=0)
    c, d = np.roll(b, -1, axis=1), np.roll(a, -1, axis=1)
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return vertices, faces


def bumped_sheet(n: int = 48, amplitude: float = 0.02) -> tuple[np.ndarray, np.ndarray]:
    """An open square sheet over [-1, 1]^2 with gentle sine bumps of `amplitude` (4 x 4 of them,
    slopes up to 4 pi amplitude, 14 degrees by default): seen from both sides, it should read as
    open."""
    u = np.linspace(-1.0, 1.0, n + 1)
    x, y = np.meshgrid(u, u, indexing="ij")
    z = amplitude * np.sin(4 * np.pi * x) * np.sin(4 * np.pi * y)
    index = np.arange((n + 1) ** 2).reshape(n + 1, n + 1)
    a, b, c, d = index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]
    faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                            np.stack([a, c, d], -1).reshape(-1, 3)])
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1), faces


def cube_with_inner_wall(n: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """`tiled_cube(n)` (n even) with a wall inside it: an n x n grid in the plane x = 0 whose
    rim is the cube's own ring of vertices at x = 0 (shared, not copied). The wall's faces come
    after the cube's and no view can see them; its inner vertices belong to it alone."""
    vertices, faces = tiled_cube(n)
    u = np.linspace(-0.5, 0.5, n + 1)
    y, z = (g.ravel() for g in np.meshgrid(u, u, indexing="ij"))
    wall = np.stack([np.zeros(len(y)), y, z], axis=1)
    rim = (np.abs(y) == 0.5) | (np.abs(z) == 0.5)
    index = np.empty(len(wall), np.int64)
    for i in np.flatnonzero(rim):  # the cube's vertex at the same place
        index[i] = np.flatnonzero((np.abs(vertices - wall[i]) < 1e-12).all(axis=1))[0]
    index[~rim] = len(vertices) + np.arange((~rim).sum())
    grid = index.reshape(n + 1, n + 1)
    a, b, c, d = grid[:-1, :-1], grid[1:, :-1], grid[1:, 1:], grid[:-1, 1:]
    wall_faces = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3),
                                 np.stack([a, c, d], -1).reshape(-1, 3)])
    return np.vstack([vertices, wall[~rim]]), np.vstack([faces, wall_faces])


def box_with_opening(opening: float = 0.5, plate: float = 0.2,
                     height: float = -0.95) -> tuple[np.ndarray, np.ndarray]:
    """A closed cube of edge 2 ([-1, 1]^3) whose top (y = 1) has a square opening of half-side
    `opening` in its middle, and a square plate of half-side `plate` / 2 at y = `height`,
    centred, facing up (faces -2 and -1): the plate sees the sky through the opening alone,
    and its underside, just above the floor, no view sees."""
    vertices, faces = cube(2.0)
    sides = faces[np.r_[0:6, 8:12]]          # every side but the top (+y, faces 6 and 7)
    h, p = opening, plate / 2.0
    ring = np.array([[-1, 1, -1], [1, 1, -1], [1, 1, 1], [-1, 1, 1],
                     [-h, 1, -h], [h, 1, -h], [h, 1, h], [-h, 1, h]], float)
    top = np.array([[o, (o + 1) % 4, 4 + (o + 1) % 4] for o in range(4)]
                   + [[o, 4 + (o + 1) % 4, 4 + o] for o in range(4)]) + len(vertices)
    square = np.array([[-p, height, -p], [p, height, -p], [p, height, p], [-p, height, p]])
    first = len(vertices) + len(ring)
    plate_faces = np.array([[0, 2, 1], [0, 3, 2]]) + first   # normal +y
    return (np.vstack([vertices, ring, square]), np.vstack([sides, top, plate_faces]))


def box_on_ground(ground: float = 3.0) -> tuple[np.ndarray, np.ndarray]:
    """A ground square of side 2 `ground` at y = 0, two triangles (faces 0 and 1), and a unit
    box standing on its middle (x, z in [-1/2, 1/2], y in [0, 1]) without a bottom, ten
    triangles: the low-poly scene where a contact shadow falls inside two large faces."""
    g = ground
    vertices = np.array([[-g, 0, -g], [g, 0, -g], [g, 0, g], [-g, 0, g],
                         [-.5, 0, -.5], [.5, 0, -.5], [.5, 0, .5], [-.5, 0, .5],
                         [-.5, 1, -.5], [.5, 1, -.5], [.5, 1, .5], [-.5, 1, .5]])
    quads = [(4, 5, 9, 8), (5, 6, 10, 9), (6, 7, 11, 10), (7, 4, 8, 11), (8, 9, 10, 11)]
    faces = [(0, 2, 1), (0, 3, 2)] + [t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))]
    return vertices, np.array(faces)
