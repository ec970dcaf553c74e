"""The texel channel (SPEC §7): surface points tested against the face channel's views in the
pass that counts them (kernels/texels.cl), and their PMI from the face channel's p(V).

Each batch of views the rasteriser draws exports its resolved (depth, face) keys beside its
counts; `TexelPass.tapped` hands the counts on to the face channel and enqueues the texel
kernel on the keys, on a queue of its own, while the next batch is rasterised. Per texel the
kernel adds, view by view in view order, U = sum_v t(v) a(v, t) and
W = sum_v t(v) a(v, t) (log2 a(v, t) - log2 a_v), a(v, t) = vis_v(t) g_v(t), t(v) = 1 (p(v) by
area) or w_v / a_v (importances). With q(v, t) = p(v) a(v, t) / a_v = t(v) a(v, t) / total
(total = sum_v a_v, or the importances' sum over the views that see something):
PMI(t) = sum_v p(v|t) log2(p(v|t) / p(v)) = W / U - log2(U / total).

Under measure="visibility" (SPEC §5's last bullet) the kernel's other entry also adds formula
(8)'s sums, sum_v |d| vis_v(t) and sum_v |d| on either side of the texel's normal (d = n_t . e_v,
e_v the unit vector from x_t to the eye, u_v orthographic), and AO_vis(t) is their ratio on the
side its face's open side is on (`VisibilitySums.normal_side_open`, the face sums of the same
run): no clip, no tone.
"""
from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pyopencl as cl
import scipy.sparse

from .channel import Channel, pixels_per_view
from .opencl import keep_while_running
from .raster import Progress, Rasteriser
from .visibility import VisibilitySums

GROUP = 64  # texels per work-group


@dataclass(frozen=True)
class TexelChannel:
    """What the views say of T texels: pmi (T,) float64 PMI(t) in bits, NaN where no view sees
    the texel; seen (T,) bool; visibility (T,) float64 AO_vis(t) in [0, 1] (1 open, 0 where
    unseen or no view faces the open side) under measure "visibility", else None."""

    pmi: np.ndarray
    seen: np.ndarray
    visibility: np.ndarray | None

    @property
    def unseen(self) -> int:
        """How many texels no view sees, an int."""
        return int((~self.seen).sum())


class TexelPass:
    """T surface points of a mesh (vertices (N, 3) float64, faces (F, 3), as `compute` is
    given them), `points` (T, 3) float64 in mesh units on the faces `on` (T,) (indices
    into `faces`), to be tested against the views of one run.

    Give `tapped` the run's rasteriser (and, under measure "visibility", the run's face
    `VisibilitySums`) and the counts' batches pass through it; `channel` then gives the texels'
    PMI (and visibility) from the run's face channel. `sums` (T, 2) float64 holds U and W
    (module docstring) once the batches are through, `visibility_sums` (T, 4) float64 the
    formula (8) sums (or None where they were not asked for).
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, points: np.ndarray,
                 on: np.ndarray):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.mesh_faces = np.asarray(faces)
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        on = np.asarray(on).reshape(-1)
        if len(points) != len(on):
            raise ValueError(f"{len(points)} texel points but {len(on)} faces")
        # the kernel takes the texels in space-filling-curve order: neighbouring work-items
        # then read neighbouring pixels of every view's keys, which stay in cache
        self.order = spatial_order(points)
        self.points = np.ascontiguousarray(points[self.order])
        self.faces = np.ascontiguousarray(on[self.order], dtype=np.uint32)
        self.walked_sums = np.zeros((len(points), 2))
        self.walked_visibility: np.ndarray | None = None
        self.face_sums: VisibilitySums | None = None

    @property
    def sums(self) -> np.ndarray:
        """(T, 2) float64: U and W of each texel, in the order it was given."""
        return self._given_order(self.walked_sums)

    @property
    def visibility_sums(self) -> np.ndarray | None:
        """(T, 4) float64, in the order the texels were given: sum_v |d| vis_v(t) and sum_v |d|
        over the views on the normal's side (d > 0), then over those on the other (d < 0);
        None unless `tapped` was given the face sums."""
        if self.walked_visibility is None:
            return None
        return self._given_order(self.walked_visibility)

    def _given_order(self, walked: np.ndarray) -> np.ndarray:
        given = np.empty_like(walked)
        given[self.order] = walked
        return given

    def tapped(self, rasteriser: Rasteriser, weights: np.ndarray | None,
               progress: Progress | None = None, visible: np.ndarray | None = None,
               face_sums: VisibilitySums | None = None) -> Iterator[scipy.sparse.csr_array]:
        """The rasteriser's batches of counts (as `Rasteriser.count_batches` yields them, with
        `visible` marks where given), each batch's keys tested by the texel kernel on the way;
        weights (V,) the run's importances or None; face_sums, the run's face sums of measure
        "visibility" (the batches must pass through them too) or None: with them the kernel
        adds the texels' formula (8) sums as well. The texels' sums are complete once the
        batches are exhausted."""
        self.face_sums = face_sums
        rt = rasteriser.rt
        queue = cl.CommandQueue(rt.context)
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        points = cl.Buffer(rt.context, flags, hostbuf=np.ascontiguousarray(
            rasteriser.frame.points(self.points).T if len(self.points) else np.zeros((3, 1))))
        faces = cl.Buffer(rt.context, flags, hostbuf=self.faces if len(self.faces)
                          else np.zeros(1, np.uint32))
        planes = cl.Buffer(rt.context, flags, hostbuf=face_planes(
            rasteriser.frame.points(self.vertices), self.mesh_faces))
        added = [self.walked_sums]
        if face_sums is not None:
            self.walked_visibility = np.zeros((len(self.points), 4))
            added.append(self.walked_visibility)
        buffers = [cl.Buffer(rt.context, cl.mem_flags.READ_WRITE | cl.mem_flags.COPY_HOST_PTR,
                             hostbuf=array if len(array) else np.zeros((1, array.shape[1])))
                   for array in added]
        name = "add_texel_views" if face_sums is None else "add_texel_visibility_views"
        kernel = rt.kernels[name]
        first, pending, inputs = 0, None, []
        try:
            for counts, keys in rasteriser.batches(progress=progress, visible=visible,
                                                   with_keys=True):
                views = counts.shape[0]
                terms = view_terms(counts, None if weights is None
                                   else weights[first:first + views])
                table = np.ascontiguousarray(rasteriser.camera_table[first:first + views])
                if pending is not None:   # the batch before is done with its keys
                    rt.wait(pending, name, holding=inputs)
                if len(self.points):
                    inputs = [cl.Buffer(rt.context, cl.mem_flags.READ_ONLY
                                        | cl.mem_flags.USE_HOST_PTR, hostbuf=array)
                              for array in (table, terms, keys)]   # kept until it is done
                    pending = kernel(queue, (-(-len(self.points) // GROUP) * GROUP,),
                                     (GROUP,), points, faces, planes, np.uint32(len(self.points)),
                                     inputs[0], inputs[1], np.uint32(views), inputs[2],
                                     np.int32(rasteriser.width), np.int32(rasteriser.height),
                                     np.int32(rasteriser.cameras.orthographic), *buffers)
                first += views
                yield counts
        except BaseException:   # stopped: the last kernel may still read its batch
            if pending is not None:
                keep_while_running(pending, inputs)
            raise
        if pending is not None:
            rt.wait(pending, name, holding=inputs)
        if len(self.points):
            for array, buffer in zip(added, buffers):   # behind the finished kernel
                cl.enqueue_copy(queue, array, buffer)

    def channel(self, face_channel: Channel, weights: np.ndarray | None) -> TexelChannel:
        """PMI(t) from the sums `tapped` made and the run's face channel (its a_v), with the
        run's importances (V,) or None; and AO_vis(t) where `tapped` had the face sums, on the
        side of each texel's normal its face's open side is on."""
        a_v = face_channel.a_v
        total = a_v.sum() if weights is None else weights[a_v > 0].sum()
        u, w = self.sums.T
        seen = u > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            pmi = np.where(seen, w / u - np.log2(u / total), np.nan)
        visibility = None
        if self.walked_visibility is not None:
            normal_open = self.face_sums.normal_side_open()[self.faces]
            walked = self.walked_visibility
            weighted, weights_sum = np.where(normal_open[:, None], walked[:, :2],
                                             walked[:, 2:]).T
            visibility = self._given_order(np.divide(
                weighted, weights_sum, out=np.zeros(len(walked)), where=weights_sum > 0))
        return TexelChannel(pmi, seen, visibility)


MORTON_BITS = 10  # per axis of the texels' order: a 30-bit code


def spatial_order(points: np.ndarray) -> np.ndarray:
    """Indices (T,) sorting points (T, 3) by the Morton (Z-order) code of their cell in a
    1024^3 grid over their box, the given order kept within a cell."""
    if not len(points):
        return np.zeros(0, np.int64)
    low, high = points.min(axis=0), points.max(axis=0)
    extent = float((high - low).max())
    scale = (2**MORTON_BITS - 1) / extent if extent > 0 else 0.0
    cells = np.minimum((points - low) * scale, 2**MORTON_BITS - 1).astype(np.uint64)
    code = np.zeros(len(points), np.uint64)
    for bit in range(MORTON_BITS):
        for axis in range(3):
            code |= ((cells[:, axis] >> np.uint64(bit)) & np.uint64(1)) << np.uint64(3 * bit + axis)
    return np.argsort(code, kind="stable")


def face_planes(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(F, 4) float64 per face of vertices (N, 3): its unit normal n (`unit_normals`) and
    n . a, a its first corner: the plane n . x = n . a."""
    normals = unit_normals(vertices, faces)
    offsets = (normals * vertices[faces[:, 0]]).sum(axis=1)
    return np.ascontiguousarray(np.concatenate([normals, offsets[:, None]], axis=1))


def unit_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Geometric unit normals (F, 3) float64 of the faces (F, 3) of vertices (N, 3), (b - a) x
    (c - a) normalised; 0 for a face of zero area (which no texel lies on)."""
    corners = vertices[faces]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    length = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.ascontiguousarray(np.divide(normals, length, out=np.zeros_like(normals),
                                          where=length > 0))


def view_terms(counts: scipy.sparse.csr_array, weights: np.ndarray | None) -> np.ndarray:
    """(B, 2) per view of a batch of counts (B, F): t(v) (1, or w_v / a_v with importances; 0
    for a view that sees nothing) and log2 a_v (0 there)."""
    a_v = pixels_per_view(counts)
    seeing = a_v > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        t = seeing * 1.0 if weights is None else np.where(seeing, weights / a_v, 0.0)
        return np.ascontiguousarray(np.stack([t, np.where(seeing, np.log2(a_v), 0.0)], axis=1))
