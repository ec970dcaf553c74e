"""measure="visibility" (SPEC §5): the paper's classic AO, formula (8), estimated from the same
pixel counts as the channel instead of from rays.

P(v, o) is the area in pixels face o would cover in view v if nothing occluded it (its projected
triangle's exact area, clipped to the image); f(v, o) = min(1, a(v, o) / P(v, o)) its visible
fraction. Each face's open side is the side of its normal from which sum_v a(v, o) is larger (a
tie: the normal's side), and AO_vis(o) = sum_v w f / sum_v w with w = max(0, n . e_v), n turned
to the open side, e_v the unit vector from the centroid to the eye (orthographic: u_v). Hidden
views count with f = 0, so the sums run over views x faces: kernels/visibility.cl adds each
batch of views into six running sums per face (a, w f and w, on either side), face by face in
view order, so kept, streamed and distributed runs give the same bits however the views are
batched.
"""
from __future__ import annotations

import threading
from collections.abc import Iterator

import numpy as np
import pyopencl as cl
import scipy.sparse

from .cameras import Cameras, UnitFrame
from .mesh import largest_distance, used_points
from .opencl import Runtime
from .probe import runtime
from .raster import camera_table
from .sums import sums_runtime

MEASURES = ("pmi", "visibility")
DEFAULT_MEASURE = "pmi"  # the paper's PMI map
GROUP = 64  # work-items per work-group: faces
BATCH_VIEWS = 32  # views of kept counts that `face_visibility` adds at a time
_launching = threading.Lock()  # the kernel's arguments are set, then it is enqueued


def checked_measure(measure: object) -> str:
    """The measure's name if it is one of MEASURES, else ValueError."""
    if not isinstance(measure, str) or measure not in MEASURES:
        raise ValueError(f"measure must be one of {', '.join(map(repr, MEASURES))}, "
                         f"got {measure!r}")
    return measure


class VisibilitySums:
    """The running sums of formula (8) over the views of `cameras`, for the mesh vertices (N, 3)
    float64 and faces (F, 3) uint32 (as `checked_mesh` returns them): `add` the counts of
    consecutive batches of views in view order (or let `passing` add them as they go by), then
    `ao`. The kernel runs on `device` (a part of an OpenCL device's name), by default the
    channel's sums' PoCL (`sums_runtime`): the same bits whatever device rasterises."""

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, cameras: Cameras,
                 device: str | None = None):
        self.rt: Runtime = sums_runtime() if device is None else runtime(device)
        frame = UnitFrame.of(vertices, faces)
        radius = largest_distance(frame.points(used_points(vertices, faces)))
        self.table = camera_table(frame.cameras(cameras), radius)
        self.resolution = cameras.resolution
        self.orthographic = cameras.orthographic
        self.n_faces = len(faces)
        self.views_added = 0
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        points = np.ascontiguousarray(np.nan_to_num(frame.points(vertices)))  # unused: any
        self.vertices = cl.Buffer(self.rt.context, flags, hostbuf=points)
        self.faces = cl.Buffer(self.rt.context, flags,
                               hostbuf=np.ascontiguousarray(faces, np.uint32))
        self.sums = np.zeros((self.n_faces, 6))
        self.sums_buffer = cl.Buffer(self.rt.context, cl.mem_flags.READ_WRITE
                                     | cl.mem_flags.COPY_HOST_PTR, hostbuf=self.sums)

    def add(self, counts: scipy.sparse.csr_array) -> scipy.sparse.csc_array:
        """Add the next batch of views, its counts a (B, F) (non-negative); returns P (B, F)
        in pixels at the counts' non-zeros, float64."""
        first = self.views_added
        views = counts.shape[0]
        if first + views > len(self.table) or counts.shape[1] != self.n_faces:
            raise ValueError(f"counts of shape {counts.shape} do not follow views 0..{first - 1} "
                             f"of {len(self.table)} views x {self.n_faces} faces")
        columns = scipy.sparse.csc_array(counts, dtype=np.float64)
        columns.sum_duplicates()   # rows sorted within each face's column, as the kernel reads
        columns.eliminate_zeros()
        areas = np.empty(max(1, columns.nnz))
        context, mf = self.rt.context, cl.mem_flags
        inputs = [cl.Buffer(context, mf.READ_ONLY | mf.COPY_HOST_PTR, hostbuf=array)
                  for array in (np.ascontiguousarray(self.table[first:first + views]),
                                columns.indptr.astype(np.uint64),
                                _at_least_one(columns.indices.astype(np.uint32)),
                                _at_least_one(columns.data))]
        areas_buffer = cl.Buffer(context, mf.WRITE_ONLY, areas.nbytes)
        width, height = self.resolution
        with _launching:
            ran = self.rt.kernels["visibility_sums"](
                self.rt.sums_queue, (-(-self.n_faces // GROUP) * GROUP,), (GROUP,),
                self.vertices, self.faces, np.uint32(self.n_faces), inputs[0], np.uint32(views),
                np.int32(width), np.int32(height), np.int32(self.orthographic), *inputs[1:],
                areas_buffer, self.sums_buffer)
        self.rt.wait(ran, "visibility_sums", holding=(inputs, areas_buffer))
        cl.enqueue_copy(self.rt.sums_queue, areas, areas_buffer)   # behind the finished kernel
        self.views_added += views
        return scipy.sparse.csc_array((areas[:columns.nnz], columns.indices, columns.indptr),
                                      shape=columns.shape)

    def passing(self, batches: Iterator[scipy.sparse.csr_array]
                ) -> Iterator[scipy.sparse.csr_array]:
        """The batches of counts, each added on its way through."""
        for batch in batches:
            self.add(batch)
            yield batch

    def ao(self, views: int | None = None) -> np.ndarray:
        """AO_vis per face (F,) float64 in [0, 1], 1 open, of the first `views` views (default
        all): 0 where no view faces the open side (a face of no area, or one no view sees).
        Needs exactly those views added; more may be added later (a sphere's next level)."""
        normal_open = self.normal_side_open(views)
        open_side = np.where(normal_open[:, None], self.sums[:, :3], self.sums[:, 3:])
        _, weighted, weights = open_side.T
        return np.divide(weighted, weights, out=np.zeros(self.n_faces), where=weights > 0)

    def normal_side_open(self, views: int | None = None) -> np.ndarray:
        """(F,) bool: True where a face's open side is its normal's (sum_v a(v, o) over the
        views on that side at least the other side's: a tie, and a face no view sees, too),
        False where it is the other side, over the first `views` views (default all). Needs
        exactly those views added."""
        views = len(self.table) if views is None else views
        if self.views_added != views:
            raise ValueError(f"{self.views_added} of {views} views were added")
        cl.enqueue_copy(self.rt.sums_queue, self.sums, self.sums_buffer)   # kernels all done
        return ~(self.sums[:, 3] > self.sums[:, 0])


def face_visibility(vertices: np.ndarray, faces: np.ndarray, cameras: Cameras,
                    counts: scipy.sparse.csr_array) -> np.ndarray:
    """AO_vis per face (F,) float64 from the counts a (V, F) of every view of `cameras`, added
    BATCH_VIEWS views at a time (the same bits as any other batches)."""
    sums = VisibilitySums(vertices, faces, cameras)
    for first in range(0, counts.shape[0], BATCH_VIEWS):
        sums.add(counts[first:first + BATCH_VIEWS])
    return sums.ao()


def projected_areas(vertices: np.ndarray, faces: np.ndarray, cameras: Cameras,
                    where: scipy.sparse.csr_array, device: str | None = None
                    ) -> scipy.sparse.csr_array:
    """P(v, o) in pixels, float64, at the non-zeros of `where` (V, F): the area face o's
    triangle (vertices (N, 3), faces (F, 3) uint32) would cover in view v of `cameras` if nothing
    occluded it, clipped to the image, exact up to rounding."""
    return VisibilitySums(vertices, faces, cameras, device).add(where).tocsr()


def _at_least_one(array: np.ndarray) -> np.ndarray:
    """`array`, or one zero of its type where it is empty (OpenCL has no empty buffers)."""
    return np.ascontiguousarray(array) if len(array) else np.zeros(1, array.dtype)
