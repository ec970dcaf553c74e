"""Cameras around a mesh (SPEC §2): bounding sphere, eyes, orientation and projection scale."""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .mesh import box, largest_distance, used_points

UP_HINT = np.array([0.0, 1.0, 0.0])
UP_HINT_NEAR_POLE = np.array([0.0, 0.0, 1.0])
POLE_COSINE = 0.99


def bounding_sphere(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre c, (3,) float64, of the AABB of the vertices (N, 3) that faces (F, 3) use, and the
    radius max |x - c| over them (a float), both in mesh units."""
    used = used_points(vertices, faces)
    low, high = box(used)
    centre = (low + high) / 2.0
    return centre, largest_distance(used, centre)


@dataclass(frozen=True)
class UnitFrame:
    """The bounding sphere's frame, in which the rasteriser works: x -> (x - centre) 2^-exponent.

    The power of two is the bounding radius's (radius = m 2^exponent, 0.5 <= m < 1), so every
    used vertex lies within the unit ball, and scaling is exact: a mesh and the same mesh in other
    units rasterise alike, whatever their magnitude (1e-30 or 1e38).
    """

    centre: np.ndarray
    exponent: int

    @classmethod
    def of(cls, vertices: np.ndarray, faces: np.ndarray) -> "UnitFrame":
        return cls.around(*bounding_sphere(vertices, faces))

    @classmethod
    def around(cls, centre: np.ndarray, radius: float) -> "UnitFrame":
        """The frame of a bounding sphere (`bounding_sphere`'s centre and radius)."""
        return cls(centre, int(np.frexp(radius)[1]) if radius > 0 else 0)

    def spans_area(self, vertices: np.ndarray, faces: np.ndarray) -> bool:
        """Whether any face (F, 3) of vertices (N, 3) has area in this frame: its edges' cross
        product, float64 as the kernels' flag_flat_faces takes it, is not zero (where all are,
        no face covers a pixel). Runs of faces growing from the first: a mesh's first faces
        usually answer."""
        start, run = 0, 1024
        while start < len(faces):
            a, b, c = (self.points(vertices[faces[start:start + run, k]]) for k in range(3))
            if np.cross(b - a, c - a).any():
                return True
            start, run = start + run, 8 * run
        return False

    def points(self, points: np.ndarray) -> np.ndarray:
        """Points (..., 3) in mesh units, in this frame (float64)."""
        return np.ldexp(np.asarray(points, dtype=np.float64) - self.centre, -self.exponent)

    def cameras(self, cameras: "Cameras") -> "Cameras":
        """The same cameras with eyes and target in this frame."""
        return dataclasses.replace(cameras, eyes=self.points(cameras.eyes),
                                   target=self.points(cameras.target))


def fovy_for_distance(distance: float) -> float:
    """Vertical field of view (radians) at which the bounding sphere touches the image rows."""
    return 2.0 * float(np.arcsin(1.0 / distance))


@dataclass(frozen=True)
class Cameras:
    """Pinhole (or orthographic) cameras looking at `target`, one per row of `eyes`.

    eyes (V, 3), target (3,), fovy in radians, resolution (W, H) in pixels. Orthographic views
    use rays parallel to the view direction and an image half-height of |eye - target| sin(fovy/2),
    which is the bounding-sphere radius R for the cameras of `around`.
    """

    eyes: np.ndarray
    target: np.ndarray
    fovy: float
    resolution: tuple[int, int]
    orthographic: bool = False

    @staticmethod
    def around(centre: np.ndarray, radius: float, directions: np.ndarray, distance: float,
               resolution: tuple[int, int], orthographic: bool = False) -> "Cameras":
        """Cameras at e_v = c + k R u_v looking at c: centre c (3,) and radius R in mesh units,
        unit directions u_v (V, 3), distance factor k > 1, resolution (W, H) in pixels; the
        vertical field of view 2 asin(1/k) radians."""
        eyes = centre[None, :] + distance * radius * directions
        return Cameras(eyes, np.asarray(centre, dtype=np.float64), fovy_for_distance(distance),
                       resolution, orthographic)

    def frames(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Right, image-up and forward unit vectors, each (V, 3) float64."""
        forward = self.target[None, :] - self.eyes
        forward /= np.linalg.norm(forward, axis=1)[:, None]
        near_pole = np.abs(forward[:, 1]) > POLE_COSINE  # |d . Y|
        hint = np.where(near_pole[:, None], UP_HINT_NEAR_POLE, UP_HINT)
        right = np.cross(forward, hint)
        right /= np.linalg.norm(right, axis=1)[:, None]
        return right, np.cross(right, forward), forward

    def scales(self) -> np.ndarray:
        """Pixels per unit of x/z (perspective) or of x in mesh units (orthographic), (V,)
        float64."""
        half_height = self.resolution[1] / 2.0
        if self.orthographic:
            reach = np.linalg.norm(self.eyes - self.target[None, :], axis=1)
            return half_height / (reach * np.sin(self.fovy / 2.0))
        return np.full(len(self.eyes), half_height / np.tan(self.fovy / 2.0))
