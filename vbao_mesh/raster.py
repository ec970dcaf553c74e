"""Per-view face coverage: drives the stages of kernels/coverage.cl over batches of views."""
from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pyopencl as cl
import scipy.sparse

from .cameras import Cameras
from .mesh import checked_mesh
from .opencl import TILE, Runtime, runtime

Progress = Callable[[int, int], None]
MAX_SIDE = 16384          # pixels; keeps fixed-point coordinates and short bboxes in range
MAX_BATCH = 4             # views per launch
BATCH_BYTES = 1 << 30     # device memory a batch may use
CAMERA_STRIDE = 16        # doubles per camera, as in the kernels
GROUP = 64                # global sizes are padded to a multiple of this
NO_FACE = 0xFFFFFFFF      # item-buffer value of a background pixel
TILE_GROUP = 16           # tiles per work-group in fine rasterisation
TRIANGLE_BYTES = 64       # one setup record per triangle and view, as in the kernels


def checked_resolution(resolution: tuple[int, int]) -> tuple[int, int]:
    """(W, H) as ints in 1..MAX_SIDE, or ValueError."""
    try:
        width, height = (int(v) for v in resolution)
    except (TypeError, ValueError):
        raise ValueError(f"resolution must be (width, height), got {resolution!r}") from None
    if not (1 <= width <= MAX_SIDE and 1 <= height <= MAX_SIDE):
        raise ValueError(f"resolution must be between 1x1 and {MAX_SIDE}x{MAX_SIDE} pixels, "
                         f"got {width}x{height}")
    return width, height


def _padded(n: int) -> int:
    return -(-n // GROUP) * GROUP


class Rasteriser:
    """The mesh on one OpenCL device, rasterised view batch by view batch.

    vertices (N, 3) float64, faces (F, 3) uint32, both already checked.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, cameras: Cameras,
                 device: str | None = None):
        self.rt: Runtime = runtime(device)
        self.cameras = cameras
        self.width, self.height = checked_resolution(cameras.resolution)
        self.tiles_x = -(-self.width // TILE)
        self.tiles_y = -(-self.height // TILE)
        self.n_vertices, self.n_faces = len(vertices), len(faces)
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        self.vertices = cl.Buffer(self.rt.context, flags, hostbuf=vertices)
        self.faces = cl.Buffer(self.rt.context, flags, hostbuf=faces)
        self.flat = cl.Buffer(self.rt.context, cl.mem_flags.READ_WRITE, max(1, len(faces)))
        self.rt.kernels["flag_flat_faces"](self.rt.queue, (_padded(self.n_faces),), None,
                                           self.faces, self.vertices, np.uint32(self.n_faces),
                                           self.flat)
        right, up, forward = cameras.frames()
        table = np.zeros((len(cameras.eyes), CAMERA_STRIDE))
        for column, vectors in zip((0, 3, 6, 9), (cameras.eyes, right, up, forward)):
            table[:, column:column + 3] = vectors
        table[:, 12] = cameras.scales()
        self.camera_table = table
        self._buffers: dict[str, cl.Buffer] = {}

    def batch_size(self, with_items: bool) -> int:
        """Views per launch that keep a batch's buffers within BATCH_BYTES (setup records, about
        two binned copies of each, boxes and counts per face; screen data per vertex)."""
        per_view = (self.n_faces * (3 * TRIANGLE_BYTES + 12) + self.n_vertices * 16
                    + self.tiles_x * self.tiles_y * 12
                    + (self.width * self.height * 4 if with_items else 0))
        return int(max(1, min(MAX_BATCH, BATCH_BYTES // per_view, len(self.camera_table))))

    def batches(self, with_items: bool = False,
                progress: Progress | None = None) -> Iterator[tuple[np.ndarray, np.ndarray | None]]:
        """Yield (counts (B, F) uint32, item buffers (B, H, W) uint32 or None) per view batch.

        An item-buffer pixel holds the index of the face it sees, or 0xFFFFFFFF for background.
        """
        total = len(self.camera_table)
        size = self.batch_size(with_items)
        for first in range(0, total, size):
            yield self._rasterise(self.camera_table[first:first + size], with_items)
            if progress is not None:
                progress(min(first + size, total), total)

    def counts(self, progress: Progress | None = None) -> scipy.sparse.csr_array:
        """Pixel counts a(v, o) of every view, a sparse (V, F) uint32 array."""
        data, columns, lengths = [], [], []
        for block, _ in self.batches(progress=progress):
            flat = np.flatnonzero(block)
            rows, cols = np.divmod(flat, self.n_faces)
            data.append(block.ravel()[flat])
            columns.append(cols.astype(np.int32))
            lengths.append(np.bincount(rows, minlength=len(block)))
        indptr = np.concatenate([[0], np.cumsum(np.concatenate(lengths))])
        return scipy.sparse.csr_array((np.concatenate(data), np.concatenate(columns), indptr),
                                      shape=(len(self.camera_table), self.n_faces))

    def _scratch(self, name: str, nbytes: int) -> cl.Buffer:
        """A device buffer of at least `nbytes` kept for the next batch: fresh memory costs
        page faults, so every batch after the first reuses the first one's buffers."""
        buffer = self._buffers.get(name)
        if buffer is None or buffer.size < nbytes:
            buffer = self._buffers[name] = cl.Buffer(self.rt.context, cl.mem_flags.READ_WRITE,
                                                     max(1, nbytes))
        return buffer

    def _zeroed(self, name: str, nbytes: int) -> cl.Buffer:
        buffer = self._scratch(name, nbytes)
        cl.enqueue_fill_buffer(self.rt.queue, buffer, np.uint8(0), 0, nbytes)
        return buffer

    def _rasterise(self, table: np.ndarray, with_items: bool):
        queue, k = self.rt.queue, self.rt.kernels
        views, nv, nf = len(table), np.uint32(self.n_vertices), np.uint32(self.n_faces)
        width, height = np.int32(self.width), np.int32(self.height)
        tx, ty = np.uint32(self.tiles_x), np.uint32(self.tiles_y)
        ortho = np.int32(self.cameras.orthographic)
        n_tiles = views * self.tiles_x * self.tiles_y
        faces_grid = (_padded(self.n_faces), views)

        cameras = self._scratch("cameras", table.nbytes)
        cl.enqueue_copy(queue, cameras, np.ascontiguousarray(table))
        screen = self._scratch("screen", 8 * views * self.n_vertices)
        depth = self._scratch("depth", 8 * views * self.n_vertices)
        status = self._zeroed("status", 4)
        k["project_vertices"](queue, (_padded(self.n_vertices), views), None, self.vertices,
                              cameras, nv, width, height, ortho, screen, depth, status)
        flag = np.zeros(1, np.int32)
        cl.enqueue_copy(queue, flag, status)
        if flag[0]:
            raise ValueError("a vertex lies behind a camera or projects too far outside the image "
                             "(more than 2^19 pixels); move the cameras back")

        bbox = self._scratch("bbox", 8 * views * self.n_faces)
        triangles = self._scratch("triangles", TRIANGLE_BYTES * views * self.n_faces)
        k["setup_triangles"](queue, faces_grid, None, self.faces, self.flat, screen, depth,
                             nf, nv, width, height, bbox, triangles)

        tile_count = self._zeroed("tile_count", 4 * n_tiles)
        k["bin_count"](queue, (views,), (1,), bbox, nf, tx, ty, tile_count)
        per_tile = np.empty(n_tiles, np.uint32)
        cl.enqueue_copy(queue, per_tile, tile_count)
        tile_start = np.zeros(n_tiles + 1, np.uint64)
        np.cumsum(per_tile, out=tile_start[1:])
        tile_start_buffer = self._scratch("tile_start", tile_start.nbytes)
        cl.enqueue_copy(queue, tile_start_buffer, tile_start)
        binned = self._scratch("binned", TRIANGLE_BYTES * int(tile_start[-1]))
        tile_fill = self._zeroed("tile_count", 4 * n_tiles)
        k["bin_scatter"](queue, (views,), (1,), bbox, triangles, nf, tx, ty, tile_start_buffer,
                         tile_fill, binned)

        counts = np.empty((views, self.n_faces), np.uint32)
        counts_buffer = self._zeroed("counts", counts.nbytes)
        items = np.empty((views, self.height, self.width), np.uint32) if with_items else None
        items_buffer = self._scratch("items", items.nbytes if with_items else 4)
        # A small work-group: each work-item holds a tile of keys, and PoCL keeps a group's
        # private arrays together on its thread's stack.
        k["rasterise_tiles"](queue, (_padded(self.tiles_x * self.tiles_y), views),
                             (TILE_GROUP, 1), binned, tile_start_buffer, nf,
                             width, height, tx, ty, ortho, counts_buffer, np.int32(with_items),
                             items_buffer)
        cl.enqueue_copy(queue, counts, counts_buffer)
        if with_items:
            cl.enqueue_copy(queue, items, items_buffer)
        return counts, items


def coverage(vertices: np.ndarray, faces: np.ndarray, eyes: np.ndarray, target: np.ndarray,
             fovy: float, resolution: tuple[int, int], *, orthographic: bool = False,
             device: str | None = None, progress: Progress | None = None) -> scipy.sparse.csr_array:
    """Pixel counts a(v, o) of every face o in every view v, a sparse (V, F) uint32 array.

    eyes (V, 3) and target (3,) in mesh units, fovy in radians, resolution (W, H) in pixels.
    """
    vertices, faces = checked_mesh(vertices, faces)
    cameras = _checked_cameras(eyes, target, fovy, resolution, orthographic)
    return Rasteriser(vertices, faces, cameras, device).counts(progress)


def item_buffers(vertices: np.ndarray, faces: np.ndarray, cameras: Cameras, *,
                 device: str | None = None) -> np.ndarray:
    """Index of the face each pixel sees, (V, H, W) int64 with -1 for background."""
    vertices, faces = checked_mesh(vertices, faces)
    rasteriser = Rasteriser(vertices, faces, cameras, device)
    buffers = np.concatenate([items for _, items in rasteriser.batches(with_items=True)])
    return np.where(buffers == NO_FACE, -1, buffers.astype(np.int64))


def _checked_cameras(eyes, target, fovy, resolution, orthographic) -> Cameras:
    eyes = np.atleast_2d(np.asarray(eyes, dtype=np.float64))
    target = np.asarray(target, dtype=np.float64).reshape(3)
    if eyes.shape[1] != 3 or not np.isfinite(eyes).all() or not np.isfinite(target).all():
        raise ValueError("eyes must be finite (V, 3) and target a finite 3-vector")
    if not 0.0 < float(fovy) < np.pi:
        raise ValueError(f"fovy must lie strictly between 0 and pi radians, got {fovy}")
    if (np.linalg.norm(eyes - target, axis=1) == 0).any():
        raise ValueError("an eye coincides with the target")
    return Cameras(eyes, target, float(fovy), checked_resolution(resolution), bool(orthographic))
