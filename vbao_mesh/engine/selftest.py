"""The known-answer self-test a device passes before it is used: a tiny scene whose counts
follow from the coverage rules alone (docs/conventions.md §3), rasterised orthographic and in
perspective, and a block of the channel's sums whose values are exact in binary.

The scene lies in the plane facing its camera, on a SIDE x SIDE image at one pixel per unit, its
corners on the 1/32-pixel grid, so that snapping to the 1/256-pixel grid moves none (rounding in
the turned frame moves a corner by some 1e-13 pixels, far from a rounding boundary).
It takes every path a real mesh takes: faces of many pixels (fine rasterisation), faces whose
box holds one pixel centre or 2 x 2, a face that holds no pixel centre, a shared edge through
pixel centres (the top-left rule), coincident faces (the lower index wins) and faces in front of
others (the depth test). With sub-pixel faces, every face under 4 pixels counts its area, shared
by the centres it wins (all of its area where it holds none).

It runs in the device probe's child process (`serve_probe`, started by `probe`), never in the
process that uses the device.
"""
from __future__ import annotations

import gc
import json
import os
import sys
import time
from dataclasses import dataclass

import numpy as np
import pyopencl as cl
import scipy.sparse

from .cameras import Cameras
from .opencl import DeviceError, Runtime, all_devices, built_runtime, device_name, observe_waits
from .raster import Rasteriser
from .sums import add_block_sums, weighted_view_sums

SIDE = 32                 # image edge in pixels; the image centre is at (16, 16)
ORTHOGRAPHIC_EYE = 32.0   # orthographic: fovy 60 degrees, half-height 32 sin 30 = 16 units
PERSPECTIVE_EYE = 16.0    # perspective: fovy 90 degrees, 16 units at z = 0 span 16 pixels


SMALL_AREA = 4.0          # pixels: faces under it count their area with sub-pixel faces


@dataclass(frozen=True)
class KnownFace:
    """A triangle by its corners on the image, (x, y) in pixels, y down, at height z (towards
    the camera, in pixels), with the pixel centres it wins and those it holds (the same unless
    given)."""

    what: str
    corners: tuple[tuple[float, float], ...]
    z: float
    centres: int
    held: int | None = None

    @property
    def area(self) -> float:
        """Its area in pixels (exact: the corners are on the 1/32-pixel grid)."""
        (ax, ay), (bx, by), (cx, cy) = self.corners
        return abs((bx - ax) * (cy - ay) - (by - ay) * (cx - ax)) / 2

    def count(self, subpixel: bool) -> float:
        """a(v, o) by conventions §3: the centres it wins or, with sub-pixel faces, under
        SMALL_AREA its area x centres won / held (exact in binary for the scene's faces, where
        the kernels round up to 2^-17 pixel), or all of it where it holds none (every such face
        of the scene is visible)."""
        held = self.centres if self.held is None else self.held
        if not subpixel or self.area >= SMALL_AREA:
            return float(self.centres)
        return self.area * self.centres / held if held else self.area


def _halves(what: str, x0: float, y0: float, x1: float, y1: float, z: float, upper: int,
            lower: int, lower_held: int | None = None) -> tuple[KnownFace, KnownFace]:
    """The rectangle [x0, x1] x [y0, y1] cut along its diagonal from (x0, y0) to (x1, y1): the
    upper right half, then the lower left, winning `upper` and `lower` pixel centres (the
    lower one holding `lower_held`, if given)."""
    return (KnownFace(f"{what}, upper half", ((x0, y0), (x1, y0), (x1, y1)), z, upper),
            KnownFace(f"{what}, lower half", ((x0, y0), (x1, y1), (x0, y1)), z, lower,
                      lower_held))


# By central symmetry each half of a rectangle wins half its centres where no centre lies on
# the diagonal (12 x 8: (i + 1/2) / 12 = (j + 1/2) / 8 has no integer solution). A square's
# diagonal holds one centre per row, which the top-left rule gives to the upper right half
# (its diagonal edge runs up and left, a left edge): 8 x 8 is 28 + 8 and 28, 3 x 3 is 3 + 3
# and 3, and so for the small faces of squares whose boxes hold 2 x 2 and 1 centres, 1 + 2 and
# 1, and 1 and 0 (the lower half then holds none). A square of 4 x 4 in front of an 8 x 8 one
# on the same diagonal hides 6 + 4 and 6 of its halves' centres. The partly hidden small face
# (3.93 px, its box 2 x 2 centres) holds (3.5, 28.5), (4.5, 28.5) and (3.5, 29.5), where
# x + y is 32 or 33, inside its long edge x + y = 33.875 (and its short ones), not (4.5, 29.5),
# and the 3 x 3 square in front of it covers the centres {4.5, 5.5, 6.5} x {26.5, 27.5, 28.5}:
# one of them.
SCENE = (
    *_halves("large faces", 2, 2, 14, 10, 0.0, 48, 48),
    *_halves("shared edge", 18, 2, 26, 10, 0.0, 36, 28),
    KnownFace("one sample", ((3.25, 14.25), (3.875, 14.375), (3.375, 14.875)), 0.0, 1),
    KnownFace("2 x 2 samples", ((6.25, 14.25), (7.875, 14.25), (6.25, 15.875)), 0.0, 3),
    *_halves("small shared edge", 14.25, 14.25, 15.75, 15.75, 0.0, 3, 1),
    *_halves("one-sample shared edge", 18.25, 14.25, 18.75, 14.75, 0.0, 1, 0, lower_held=0),
    KnownFace("sub-pixel face", ((10.125, 14.125), (10.375, 14.125), (10.125, 14.375)), 0.0, 0),
    KnownFace("depth tie, lower index", ((2, 18), (14, 18), (2, 26)), 0.0, 48),
    KnownFace("depth tie, higher index", ((2, 18), (14, 18), (2, 26)), 0.0, 0),
    *_halves("hidden face", 18, 18, 26, 26, 0.0, 36 - 10, 28 - 6),
    *_halves("face in front", 20, 20, 24, 24, 1.0, 10, 6),
    KnownFace("small face, partly hidden",
              ((2.53125, 27.53125), (5.46875, 28.40625), (3.40625, 30.46875)), 0.0, 2, held=3),
    *_halves("square in front of it", 4, 26, 7, 29, 1.0, 6, 3),
    KnownFace("small depth tie, higher index", ((3.25, 14.25), (3.875, 14.375), (3.375, 14.875)),
              0.0, 0, held=1),
)


def _turn(yaw: float, pitch: float) -> np.ndarray:
    """(3, 3): a pitch about x, then a yaw about y. A camera on +z looking at the origin, turned
    so with its target, keeps its roll (its right axis stays horizontal, `Cameras.frames`), so
    that the scene turned with it projects where it did."""
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    return (np.array([[cy, 0.0, sy], [0.0, 1.0, 0.0], [-sy, 0.0, cy]])
            @ np.array([[1.0, 0.0, 0.0], [0.0, cp, -sp], [0.0, sp, cp]]))


TURN = _turn(0.9, 0.4)                 # the cameras' frames then mix every axis
SHIFT = np.array([40.0, -24.0, 12.0])  # and the eye off the origin


def scene_mesh(orthographic: bool) -> tuple[np.ndarray, np.ndarray, Cameras]:
    """The scene's vertices (3 per face, (3F, 3) float64), faces (F, 3) and its one camera,
    turned and shifted together (`TURN`, `SHIFT`). In perspective a corner at height z is moved
    towards the axis by (eye - z) / eye, so that it projects where it is drawn."""
    eye = ORTHOGRAPHIC_EYE if orthographic else PERSPECTIVE_EYE
    corners = np.array([[x, y, face.z] for face in SCENE for x, y in face.corners])
    shrink = 1.0 if orthographic else (eye - corners[:, 2]) / eye
    facing = np.column_stack([(corners[:, 0] - SIDE / 2) * shrink,
                              (SIDE / 2 - corners[:, 1]) * shrink, corners[:, 2]])
    faces = np.arange(len(facing), dtype=np.uint32).reshape(-1, 3)
    fovy = np.pi / 3 if orthographic else np.pi / 2
    cameras = Cameras((TURN @ [0.0, 0.0, eye] + SHIFT)[None], SHIFT.copy(), fovy, (SIDE, SIDE),
                      orthographic)
    return facing @ TURN.T + SHIFT, faces, cameras


def expected_counts(subpixel: bool) -> np.ndarray:
    """(F,) the scene's counts: pixel centres, and areas of small faces with sub-pixel faces."""
    return np.array([face.count(subpixel) for face in SCENE])


def coverage_failures(rt: Runtime) -> list[str]:
    """What the scene's counts on `rt` get wrong, orthographic with sub-pixel faces and in
    perspective without; empty where all are right."""
    failures = []
    for orthographic, subpixel in ((True, True), (False, False)):
        view = "orthographic" if orthographic else "perspective"
        vertices, faces, cameras = scene_mesh(orthographic)
        try:
            counts = Rasteriser(vertices, faces, cameras, rt, subpixel).counts().toarray()[0]
        except ValueError as error:   # a vertex the kernels took to be out of range, say
            failures.append(f"{view}: {error}")
            continue
        wrong = [f"{face.what} {got:g} where {want:g}" for face, got, want
                 in zip(SCENE, counts, expected_counts(subpixel)) if got != want]
        if wrong:
            failures.append(f"{view}: " + ", ".join(wrong))
    return failures


def sums_failures(rt: Runtime) -> list[str]:
    """What the channel's sums on `rt` get wrong for two views of three faces, of counts and
    weights that are powers of two, so that every sum is exact in any order."""
    counts = scipy.sparse.csr_array(np.array([[1.0, 4.0, 0.0], [2.0, 0.0, 8.0]]))
    a = counts.data
    a_log_a = a * np.log2(a)
    t, t_log_a_v = np.array([0.5, 0.25]), np.array([2.0, 4.0])
    face_sums = np.zeros((3, 3))
    view_sums = add_block_sums(a, a_log_a, counts.indices, counts.indptr, t, t_log_a_v,
                               face_sums, rt)
    dense = counts.toarray()
    dense_a_log_a = np.where(dense > 0, dense * np.log2(np.maximum(dense, 1.0)), 0.0)
    want_faces = np.column_stack([(t[:, None] * dense).sum(axis=0),
                                  (t_log_a_v[:, None] * dense).sum(axis=0),
                                  (t[:, None] * dense_a_log_a).sum(axis=0)])
    per_face = np.array([[1.0, 0.5], [2.0, 0.25], [4.0, 0.125]])
    failures = []
    if not np.array_equal(face_sums, want_faces):
        failures.append(f"per-face channel sums {face_sums.tolist()} where {want_faces.tolist()}")
    if not np.array_equal(view_sums, dense_a_log_a.sum(axis=1)):
        failures.append(f"per-view sums of a log a {view_sums.tolist()}")
    weighted = weighted_view_sums(counts, per_face, rt)
    if not np.array_equal(weighted, dense @ per_face):
        failures.append(f"weighted view sums {weighted.tolist()} where {(dense @ per_face).tolist()}")
    return failures


def self_test_failures(rt: Runtime) -> list[str]:
    """Everything the self-test finds wrong on `rt`; empty where the device is right."""
    return coverage_failures(rt) + sums_failures(rt)


def serve_probe() -> None:
    """The device probe's child: build the kernels asked for (JSON on stdin: the device's
    index in `all_devices()`, its name, the kernels' sources) and run the self-test on them,
    reporting on stdout line by line: "built"; "running T" and "done T" as each wait sees its
    kernel run and end (T on the monotonic clock); then "result" and JSON: {"refused": why}
    where the kernels do not build, {"failures": [...]} of the self-test, or {"error": why}
    where a kernel failed. Anything else written to stdout goes to stderr. The child ends
    with os._exit: its PoCL's threads are not torn down."""
    report = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)

    def say(line: str) -> None:
        report.write(line + "\n")
        report.flush()
    request = json.load(sys.stdin)
    devices = all_devices()
    if request["device"] >= len(devices) or device_name(devices[request["device"]]) != \
            request["name"]:
        print(f"the device list differs here: {request['name']!r} is not at "
              f"{request['device']}", file=sys.stderr)
        os._exit(3)
    try:
        rt = built_runtime(devices[request["device"]], request["sources"])
    except DeviceError as error:
        result: dict = {"refused": str(error)}
    else:
        say("built")
        observe_waits(lambda what, state: say(f"{state} {time.monotonic()!r}"))
        try:
            result = {"failures": self_test_failures(rt)}
        except cl.Error as error:   # a device that cannot even run the scene
            result = {"failures": [f"it failed to run: {str(error).splitlines()[0]}"]}
        except DeviceError as error:   # a kernel that failed or ran past its bound
            result = {"error": str(error)}
        del rt   # its programs released: PoCL removes their folders where it does not cache
        gc.collect()
    say("result " + json.dumps(result))
    os._exit(0)
