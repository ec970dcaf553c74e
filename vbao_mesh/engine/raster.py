"""Per-view face coverage: drives the stages of kernels/coverage.cl over batches of views.

Every wait is on a kernel's own event, polled (`Runtime.wait`), so that signals end it; a
transfer is enqueued only behind kernels that have finished, so that it waits for copies
alone (a transfer's event, pyopencl's NannyEvent, waits for it when freed, holding the GIL)."""
from __future__ import annotations

import functools
import numbers
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np
import pyopencl as cl
import scipy.sparse

from .cameras import Cameras, UnitFrame
from .mesh import checked_mesh, largest_distance, spatial_order
from .opencl import TILE, Runtime
from .probe import runtime

Progress = Callable[[int, int], None]
MAX_SIDE = 16384          # pixels; keeps fixed-point coordinates in range
MAX_BATCH = 32            # views per launch, shared by one work-item per core
BATCH_BYTES = 1 << 26     # device memory a batch's outputs may use (views x faces x 8 bytes)
WORKER_BYTES = 2 << 30    # device memory the work-items' scratch buffers may use in all
BLOCK = 4                 # fine rasterisation's block edge in pixels, as in the kernels
CAMERA_STRIDE = 16        # doubles per camera, as in the kernels
EMPTY_KEY = 0xFF          # byte of a cleared depth key (all ones), as in the kernels
GROUP = 64                # global sizes are padded to a multiple of this
NO_FACE = 0xFFFFFFFF      # item-buffer value of a background pixel
SUBPIXEL_FLAG = 0x80000000  # count word of a face under 4 pixels, as in the kernels: its low
AREA2_BITS = 17             # bits are its visible area in pixels times 2^AREA2_BITS
CANDIDATE_BYTES = 16      # a kept sub-pixel face, as in the kernels
LANES = 4                 # faces the kernels set up at once, as in the kernels
RECORD_VISIBLE, ONLY_VISIBLE = 1, 2  # rasterise_views' visibility modes, as in the kernels
ITEM_FACES, ITEM_KEYS = 1, 2  # what rasterise_views' item buffers hold, as in the kernels
ITEM_BYTES = {0: 0, ITEM_FACES: 4, ITEM_KEYS: 8}  # bytes a pixel


def checked_resolution(resolution: tuple[int, int]) -> tuple[int, int]:
    """(W, H) as ints in 1..MAX_SIDE, or ValueError (fractions, bools and strings too)."""
    try:
        width, height = resolution
    except (TypeError, ValueError):
        raise ValueError(f"resolution must be (width, height), got {resolution!r}") from None
    if not all(_is_whole_number(side) for side in (width, height)):
        raise ValueError(f"resolution must be (width, height) in whole numbers of pixels, "
                         f"got {resolution!r}")
    width, height = int(width), int(height)
    if not (1 <= width <= MAX_SIDE and 1 <= height <= MAX_SIDE):
        raise ValueError(f"resolution must be between 1x1 and {MAX_SIDE}x{MAX_SIDE} pixels, "
                         f"got {width}x{height}")
    return width, height


def _is_whole_number(value) -> bool:
    """An int (not a bool), or a float of integral value."""
    if isinstance(value, (bool, np.bool_)):
        return False
    if isinstance(value, numbers.Integral):
        return True
    return isinstance(value, numbers.Real) and float(value).is_integer()


def checked_flag(name: str, value: bool) -> bool:
    """`value` as a bool; only True, False and numpy bools are accepted (not 0, 1 or "no")."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be True or False, got {value!r}")
    return bool(value)


def camera_table(cameras: Cameras, radius: float) -> np.ndarray:
    """(V, CAMERA_STRIDE) rows the kernels read per view: eye, right, up, forward (xyz each),
    the projection scale, and the two constants (a, b) of the depth the kernels interpolate.

    The cameras and the bounding sphere (centred at the origin, of `radius`) are in the frame the
    kernels see. Depth keeps its precision at any distance, as a function of the view-space z
    that is affine on screen and about 1/4..1 over the sphere: (z - a) b orthographic, with
    a = z_c - 2 R and b = 1/(4 R) for the sphere's centre at z_c; (a - z) b / z perspective, with
    a = z_c + 2 R the far plane and b = n / (a - n) for the near plane n = z_c - R (at least
    a / 1024), which is 1 at z = n and 0 at z = a. Both are positive at every vertex.
    """
    right, up, forward = cameras.frames()
    table = np.zeros((len(cameras.eyes), CAMERA_STRIDE))
    for column, vectors in zip((0, 3, 6, 9), (cameras.eyes, right, up, forward)):
        table[:, column:column + 3] = vectors
    table[:, 12] = cameras.scales()
    centre_z = -(cameras.eyes * forward).sum(axis=1)
    if cameras.orthographic:
        table[:, 13], table[:, 14] = centre_z - 2 * radius, 1 / (4 * radius)
    else:
        far = np.maximum(centre_z + 2 * radius, np.finfo(np.float64).tiny)
        near = np.maximum(centre_z - radius, far / 1024)
        table[:, 13], table[:, 14] = far, near / (far - near)
    return table


def _padded(n: int) -> int:
    return -(-n // GROUP) * GROUP


def numbered_by_first_use(vertices: np.ndarray, faces: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray]:
    """The vertices that `faces` use, (N', 3), in the order the faces first use them, and the
    faces (F, 3) uint32 renumbered to match: the kernels then read screen positions nearly in
    sequence as they walk the faces, not scattered over the whole vertex array."""
    corners = faces.ravel()
    first = np.full(len(vertices), len(corners), np.int64)   # unused: after every corner
    np.minimum.at(first, corners, np.arange(len(corners)))   # linear, unlike np.unique's sort
    by_first_use = np.argsort(first)[:np.count_nonzero(first < len(corners))]
    number = np.empty(len(vertices), np.uint32)
    number[by_first_use] = np.arange(len(by_first_use), dtype=np.uint32)
    return np.ascontiguousarray(vertices[by_first_use]), number[faces]


def counts_dtype(subpixel: bool, resolution: tuple[int, int]) -> np.dtype:
    """The dtype of a(v, o): uint32 pixel counts, or with sub-pixel faces floats that hold
    every pixel count exactly (float32 up to 2^24 pixels per image)."""
    if not subpixel:
        return np.dtype(np.uint32)
    return np.dtype(np.float32 if resolution[0] * resolution[1] <= 2**24 else np.float64)


class Rasteriser:
    """The mesh on one OpenCL device, rasterised view batch by view batch.

    vertices (N, 3) float64, faces (F, 3) uint32, both already checked; `device` names the
    OpenCL device (`probe.runtime`) or is its runtime. With `subpixel`, a face under
    4 pixels in a view counts its visible projected area there (docs/conventions.md §3);
    without, counts are pure pixel-centre counts.
    """

    def __init__(self, vertices: np.ndarray, faces: np.ndarray, cameras: Cameras,
                 device: str | Runtime | None = None, subpixel: bool = True):
        self.rt: Runtime = device if isinstance(device, Runtime) else runtime(device)
        self.subpixel = bool(subpixel)
        # the kernels write float32 counts where the host holds them so
        self.float_counts = counts_dtype(self.subpixel, cameras.resolution) == np.float32
        self.cameras = cameras
        self.width, self.height = checked_resolution(cameras.resolution)
        self.n_tiles = -(-self.width // TILE) * -(-self.height // TILE)
        # keys per row (rows 64-byte aligned) and rows: blocks may reach past the image
        self.key_stride = -(-(self.width + BLOCK - 1) // 8) * 8
        self.key_rows = self.height + BLOCK - 1
        # the kernels walk faces in space-filling-curve order; keys and counts keep mesh indices
        order = spatial_order(vertices, faces)
        # they see only the vertices faces use, in the order the walked faces first use them,
        # in the bounding sphere's frame (within the unit ball, whatever the mesh's units), and
        # the cameras in that frame
        frame = self.frame = UnitFrame.of(vertices, faces)
        used, walked = numbered_by_first_use(vertices, faces[order])
        unit_vertices = frame.points(used)
        # whole lanes of vertices: the padding repeats the first, which a face uses
        unit_vertices = np.concatenate([unit_vertices, np.repeat(unit_vertices[:1],
                                        -len(unit_vertices) % LANES, axis=0)])
        self.n_vertices, self.n_faces = len(unit_vertices), len(faces)
        # whole lanes of faces: the padding faces (0, 0, 0) have no area and cover nothing
        lanes = self.walked_faces = -(-self.n_faces // LANES) * LANES
        self.mark_words = -(-lanes // 32)   # uint32 words of one view's visibility marks
        walked = np.concatenate([walked, np.zeros((lanes - self.n_faces, 3), np.uint32)])
        walk_positions = np.empty(self.n_faces, np.uint32)
        walk_positions[order] = np.arange(self.n_faces, dtype=np.uint32)
        order = np.concatenate([order.astype(np.uint32), np.zeros(lanes - self.n_faces, np.uint32)])
        flags = cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR
        self.vertices = cl.Buffer(self.rt.context, flags,   # rows of x, y and z: vector loads
                                  hostbuf=np.ascontiguousarray(unit_vertices.T))
        self.faces = cl.Buffer(self.rt.context, flags, hostbuf=walked)
        self.face_ids = cl.Buffer(self.rt.context, flags, hostbuf=order)
        self.walk_positions = cl.Buffer(self.rt.context, flags, hostbuf=walk_positions)
        # each mesh face's corners by mesh index: the sub-pixel faces' test finds a face seen in
        # a key's face index in one gather
        self.mesh_corners = cl.Buffer(self.rt.context, flags,
                                      hostbuf=np.ascontiguousarray(walked[walk_positions]))
        self.flat = cl.Buffer(self.rt.context, cl.mem_flags.READ_WRITE, lanes)
        self.rt.wait(self.rt.kernels["flag_flat_faces"](
            self.rt.queue, (_padded(lanes),), None, self.faces, self.vertices,
            np.uint32(self.n_vertices), np.uint32(lanes), self.flat), "flag_flat_faces")
        radius = largest_distance(unit_vertices)
        self.camera_table = camera_table(frame.cameras(cameras), radius)

    @property
    def device_name(self) -> str:
        """'platform (version): device' name of the OpenCL device it runs on."""
        return self.rt.device_name

    def batch_size(self, items: int) -> int:
        """Views per launch that keep a batch's outputs within BATCH_BYTES (two words per face,
        and the item buffers of `items`, 0, ITEM_FACES or ITEM_KEYS)."""
        per_view = self.n_faces * 8 + self.width * self.height * ITEM_BYTES[items]
        return int(max(1, min(MAX_BATCH, BATCH_BYTES // per_view, len(self.camera_table))))

    def workers(self, views: int) -> int:
        """Work-items sharing a batch of `views`: one per compute unit, fewer when their
        scratch buffers (keys per pixel, a mark per tile, counts per face, screen data per
        vertex, kept sub-pixel faces) would exceed WORKER_BYTES."""
        per_worker = (self.key_stride * self.key_rows * 8 + self.n_tiles + self.n_faces * 4
                      + self.n_vertices * 16 + self.walked_faces * CANDIDATE_BYTES * self.subpixel)
        return int(max(1, min(self.rt.compute_units, views, WORKER_BYTES // per_worker)))

    def batches(self, with_items: bool = False, progress: Progress | None = None,
                views: slice = slice(None), visible: np.ndarray | None = None,
                with_keys: bool = False, host: HostCounts | None = None
                ) -> Iterator[tuple[scipy.sparse.csr_array, np.ndarray | None]]:
        """Per batch of the cameras' `views` (default all), yield its counts, a sparse (B, F)
        array of `counts_dtype`, and its item buffers (B, H, W) uint32, or with `with_keys` its
        resolved keys (B, H, W) uint64, or None; with `visible` (`visibility_masks`), each
        view's faces of non-zero count are marked there; with `host`, the counts are read into
        its arrays while it is `active` (so that `stacked_counts` joins them without a copy).

        An item-buffer pixel holds the index of the face it sees, or 0xFFFFFFFF for background.
        A key holds the pixel's depth interpolant (float32 bits, inverted in perspective: a
        smaller key is nearer) above the face index, or all ones for background.
        """
        items = ITEM_KEYS if with_keys else ITEM_FACES if with_items else 0
        launch = functools.partial(self._launch, items=items, visible=visible,
                                   visibility=RECORD_VISIBLE if visible is not None else 0)
        read = functools.partial(self._read_back, host=host)
        return self._pipelined(launch, read, self.batch_size(items), progress, views)

    def visibility_masks(self, views: int) -> np.ndarray:
        """Zeroed marks (views, W) uint32 of the faces that `views` views see, a bit per face,
        for `batches` to write and `view_sums` to read."""
        return np.zeros((views, self.mark_words), np.uint32)

    def view_sums(self, per_face: np.ndarray, progress: Progress | None = None,
                  views: slice = slice(None), visible: np.ndarray | None = None
                  ) -> np.ndarray:
        """(V, 2) for the cameras' `views` (default all): per view, sum_o a(v, o) per_face[o]
        over its faces in order, for per_face (F, 2) float64; the same bits as
        `channel.view_sums` of its counts, which are not read back. Given the `visible` marks
        that `batches` wrote for these views, only the faces marked are rasterised: alone they
        give every pixel the same nearest face, so the same counts, and a marked face under 4
        pixels that holds no pixel centre is counted without its cell test, which it passed
        there (so no other marks will do)."""
        weights = cl.Buffer(self.rt.context, cl.mem_flags.READ_ONLY | cl.mem_flags.COPY_HOST_PTR,
                            hostbuf=np.ascontiguousarray(per_face, np.float64))
        launch = functools.partial(self._launch, items=0, per_face=weights,
                                   visible=visible,
                                   visibility=ONLY_VISIBLE if visible is not None else 0)
        sums = self._pipelined(launch, self._read_sums, MAX_BATCH, progress, views)
        return np.concatenate([np.zeros((0, 2)), *sums])

    def _pipelined(self, launch: Callable[..., _Launched],
                   read: Callable[[_Launched], Callable[[], object]], size: int,
                   progress: Progress | None, views: slice) -> Iterator:
        """What `read` makes of each batch of at most `size` of the cameras' `views` that
        `launch` enqueued: a batch is read back before the next is launched, and used while
        the next one runs."""
        table = self.camera_table[views]
        total = len(table)
        cores = self.rt.compute_units
        size = size - size % cores if size > cores else size
        buffers = self.rt.borrow_scratch()
        result: Callable[[], object] | None = None      # the batch before
        for first in range(0, total, size):
            rows = slice(first, min(first + size, total))
            launched = launch(buffers, table[rows], rows)
            if result is not None:
                yield result()
                if progress is not None:
                    progress(first, total)
            result = read(launched)
        if result is not None:
            yield result()
            if progress is not None:
                progress(total, total)
        self.rt.return_scratch(buffers)   # only when every batch succeeded (cleared buffers
                                          # stay cleared)

    def count_batches(self, progress: Progress | None = None, views: slice = slice(None),
                      visible: np.ndarray | None = None, host: HostCounts | None = None
                      ) -> Iterator[scipy.sparse.csr_array]:
        """Per batch of the cameras' `views` (default all), its counts, a sparse (B, F) array
        of `counts_dtype` (and the `visible` marks, and the `host` arrays, as `batches` takes
        them)."""
        return (counts for counts, _ in self.batches(progress=progress, views=views,
                                                     visible=visible, host=host))

    def counts(self, progress: Progress | None = None) -> scipy.sparse.csr_array:
        """Counts a(v, o) of every view, a sparse (V, F) array of `counts_dtype`."""
        host = HostCounts(len(self.camera_table), self.n_faces)
        return stacked_counts(list(self.count_batches(progress, host=host)))

    def _scratch(self, buffers: dict[str, cl.Buffer], name: str, nbytes: int,
                 cleared: int | None = None) -> cl.Buffer:
        """The buffer `name` of at least `nbytes` from the batches' shared `buffers`, made if
        missing or too small. A buffer with a `cleared` byte is filled with it when made, and
        the kernels leave it so."""
        buffer = buffers.get(name)
        if buffer is None or buffer.size < nbytes:
            buffer = buffers[name] = cl.Buffer(self.rt.context, cl.mem_flags.READ_WRITE,
                                               max(1, nbytes))
            if cleared is not None:
                cl.enqueue_fill_buffer(self.rt.queue, buffer, np.uint8(cleared), 0, buffer.size)
        return buffer

    def _launch(self, buffers: dict[str, cl.Buffer], table: np.ndarray, rows: slice,
                items: int, per_face: cl.Buffer | None = None,
                visible: np.ndarray | None = None, visibility: int = 0) -> _Launched:
        """Enqueue the rasterisation of one batch, `table`, the `rows` of the views asked for,
        on `buffers`: its counts (and the item buffers of `items`: 0, ITEM_FACES or
        ITEM_KEYS) or, given `per_face` (F, 2) float64, only their view sums;
        with `visible` marks, RECORD_VISIBLE writes them and ONLY_VISIBLE reads them. The
        batches before have finished (`_finished`), so its copies wait for no kernel."""
        queue, kernel = self.rt.queue, self.rt.kernels["rasterise_views"]
        scratch = functools.partial(self._scratch, buffers)
        views = len(table)
        workers = self.workers(views)
        cameras = scratch("cameras", table.nbytes)
        cl.enqueue_copy(queue, cameras, np.ascontiguousarray(table))
        next_view, status = scratch("next_view", 4), scratch("status", 4)
        for counter in (next_view, status):
            cl.enqueue_fill_buffer(queue, counter, np.uint8(0), 0, 4)
        summing = per_face is not None
        per_worker_face = 4 * workers * self.n_faces
        per_view_face = 0 if summing else 4 * views * self.n_faces
        visible_marks = scratch("visible", 4 if visible is None else visible[rows].nbytes)
        if visibility == ONLY_VISIBLE:
            cl.enqueue_copy(queue, visible_marks, np.ascontiguousarray(visible[rows]))
        launched = _Launched(views, status, scratch("nonzeros", 4 * views),
                             scratch("nonzero_faces", per_view_face),
                             scratch("nonzero_counts", per_view_face),
                             scratch("items", max(4, ITEM_BYTES[items] * views * self.width
                                                  * self.height)), items,
                             scratch("view_sums", 16 * views) if summing else None,
                             visible[rows] if visibility == RECORD_VISIBLE else None,
                             visible_marks)
        candidates = scratch("candidates", CANDIDATE_BYTES * workers * self.walked_faces
                             if self.subpixel else CANDIDATE_BYTES)
        launched.kernel = kernel(
            queue, (workers,), (1,), self.vertices, self.faces, self.face_ids, self.flat,
            np.uint32(self.n_vertices), np.uint32(self.n_faces), cameras, np.uint32(views),
            next_view, np.int32(self.width), np.int32(self.height),
            np.int32(self.cameras.orthographic),
            scratch("projected", 16 * workers * self.n_vertices), status,
            scratch("keys", 8 * workers * self.key_stride * self.key_rows, EMPTY_KEY),
            np.int32(self.key_stride), scratch("marks", workers * self.n_tiles, 0),
            scratch("counts", per_worker_face, 0), launched.nonzero_faces,
            launched.nonzero_counts, launched.nonzeros, np.int32(items), launched.items,
            np.int32(self.subpixel), candidates, np.int32(self.float_counts),
            np.int32(summing), per_face if summing else cameras,
            launched.view_sums if summing else cameras, self.walk_positions,
            self.mesh_corners, np.int32(visibility), visible_marks)
        return launched

    def _read_back(self, launched: _Launched, host: HostCounts | None = None
                   ) -> Callable[[], tuple[scipy.sparse.csr_array, np.ndarray | None]]:
        """Wait for a launched batch and enqueue the copies of its outputs (its counts into
        `host`'s arrays while it is active), which run before any batch launched after: its
        buffers are then free for that batch. Returns what gives its counts and item buffers
        (or None) once copied."""
        queue = self.rt.queue
        self._finished(launched)
        nonzeros = np.empty(launched.views, np.uint32)
        cl.enqueue_copy(queue, nonzeros, launched.nonzeros)
        indptr = np.zeros(len(nonzeros) + 1, np.int64)
        np.cumsum(nonzeros, out=indptr[1:])
        if host is not None and host.active:
            faces, words = host.take(int(indptr[-1]), launched.views)
        else:
            faces, words = np.empty(indptr[-1], np.uint32), np.empty(indptr[-1], np.uint32)
        copies = [cl.enqueue_copy(queue, host[first:last], device,
                                  src_offset=4 * view * self.n_faces, is_blocking=False)
                  for view, (first, last) in enumerate(zip(indptr[:-1], indptr[1:]))
                  if last > first
                  for host, device in ((faces, launched.nonzero_faces),
                                       (words, launched.nonzero_counts))]
        if launched.visible is not None:
            copies.append(cl.enqueue_copy(queue, launched.visible, launched.visible_marks,
                                          is_blocking=False))
        items = None
        if launched.items_kind:
            items = np.empty((launched.views, self.height, self.width),
                             np.uint64 if launched.items_kind == ITEM_KEYS else np.uint32)
            copies.append(cl.enqueue_copy(queue, items, launched.items, is_blocking=False))
        queue.flush()
        return _ReadBack(self.rt, self._counts, copies, indptr, faces, words, items).result

    def _read_sums(self, launched: _Launched) -> Callable[[], np.ndarray]:
        """Wait for a batch launched with per_face; returns what gives its view sums (B, 2)."""
        self._finished(launched)
        sums = np.empty((launched.views, 2))
        cl.enqueue_copy(self.rt.queue, sums, launched.view_sums)
        return lambda: sums

    def _finished(self, launched: _Launched) -> None:
        """Wait for a launched batch's kernel; ValueError if a vertex was out of range."""
        self.rt.wait(launched.kernel, "rasterise_views")
        flag = np.empty(1, np.int32)
        cl.enqueue_copy(self.rt.queue, flag, launched.status)   # behind a finished kernel
        if flag[0]:
            raise ValueError("a vertex lies behind a camera or projects too far outside the image "
                             "(2^19 pixels or more from its corner); move the cameras back")

    def _counts(self, indptr: np.ndarray, faces: np.ndarray, words: np.ndarray
                ) -> scipy.sparse.csr_array:
        """A batch's counts as one CSR block, from its rows' (face, count word) pairs; a word
        with SUBPIXEL_FLAG holds an area."""
        # scipy wants signed indices, int32 where they fit (face ids and non-zeros below 2^31)
        small = max(self.n_faces, indptr[-1]) < 2**31
        indices = faces.view(np.int32) if small else faces.astype(np.int64)
        counts = words
        if self.float_counts:
            counts = words.view(np.float32)   # decoded by the kernels
        elif self.subpixel:
            counts = _decoded(words, counts_dtype(True, (self.width, self.height)))
        return scipy.sparse.csr_array((counts, indices, indptr.astype(indices.dtype)),
                                      shape=(len(indptr) - 1, self.n_faces))


@dataclass
class _Launched:
    """A batch of `views` on the queue, and its output buffers."""

    views: int
    status: cl.Buffer
    nonzeros: cl.Buffer
    nonzero_faces: cl.Buffer
    nonzero_counts: cl.Buffer
    items: cl.Buffer
    items_kind: int              # 0, ITEM_FACES or ITEM_KEYS
    view_sums: cl.Buffer | None
    visible: np.ndarray | None   # host marks that RECORD_VISIBLE fills
    visible_marks: cl.Buffer     # the batch's marks on the device
    kernel: cl.Event | None = None   # its rasterise_views, once launched


@dataclass
class _ReadBack:
    """A batch whose outputs the queue's `copies` are copying to host arrays, and how its
    counts are assembled from them (Rasteriser._counts)."""

    rt: Runtime
    assemble: Callable[[np.ndarray, np.ndarray, np.ndarray], scipy.sparse.csr_array]
    copies: list[cl.Event]
    indptr: np.ndarray
    faces: np.ndarray
    words: np.ndarray
    items: np.ndarray | None

    def result(self) -> tuple[scipy.sparse.csr_array, np.ndarray | None]:
        """The batch's counts and item buffers (or None), once copied (the last copy done, all
        are: the queue runs in order)."""
        if self.copies:
            self.rt.wait(self.copies[-1], "reading counts back", holding=self)
        return self.assemble(self.indptr, self.faces, self.words), self.items


class HostCounts:
    """Host arrays that consecutive batches of `views` views' counts of `n_faces` faces are read
    into, one after another, so that `stacked_counts` joins the batches without copying their
    non-zeros. A pair of arrays (faces, count words, uint32) is reserved at a time for
    RESERVE x the non-zeros per view so far times the views left: the pages no batch writes
    are never touched, and hold no memory; with a `budget` (the non-zeros a run that may stream
    keeps at most), no reserve ends past it, save for a batch that has to fit. Each batch's
    arrays are windows of its own size (`_window`): scipy copies an array that is a small view
    of a larger one, to let the larger go. Once `stop`ped (a run that streams its counts from
    then on), batches take arrays of their own."""

    def __init__(self, views: int, n_faces: int, budget: int | None = None):
        self.views_left, self.n_faces, self.budget, self.active = views, n_faces, budget, True
        self.taken = self.taken_views = self.used = 0
        self.faces = self.words = _Reserve(0)

    def stop(self) -> None:
        """Batches read from now on take arrays of their own; the reserved arrays are let go
        (the batches read into them hold them as long as they live)."""
        self.active, self.used = False, 0
        self.faces = self.words = _Reserve(0)

    def take(self, nonzeros: int, views: int) -> tuple[np.ndarray, np.ndarray]:
        """Two uint32 arrays (faces, words) of `nonzeros` for the next batch, of `views`."""
        self.taken, self.taken_views = self.taken + nonzeros, self.taken_views + views
        if self.used + nonzeros > len(self.faces):
            self._reserve(nonzeros, self.views_left - views)
        self.views_left -= views
        span = slice(self.used, self.used + nonzeros)
        self.used += nonzeros
        return _window(self.faces, span), _window(self.words, span)

    def _reserve(self, nonzeros: int, later_views: int) -> None:
        """New arrays for `nonzeros` and the expected non-zeros of `later_views` views (at most
        a face each, and within the `budget` of non-zeros taken in all); just `nonzeros` where
        the system will not reserve that much."""
        per_view = RESERVE * self.taken / max(1, self.taken_views)
        later = int(min(per_view, self.n_faces) * max(0, later_views))
        if self.budget is not None:
            later = min(later, max(0, self.budget - self.taken))
        for size in (nonzeros + later, nonzeros):
            try:
                self.faces, self.words = _Reserve(size), _Reserve(size)
                break
            except MemoryError:
                if size == nonzeros:
                    raise
        self.used = 0


RESERVE = 2  # how many times the non-zeros per view so far a `HostCounts` reserves per view


class _Reserve(np.ndarray):
    """A uint32 array that `HostCounts` hands out in windows: a view of it taken as a plain
    ndarray has the window, not the whole reserve, as its base (numpy's chain of bases stops
    where the type changes)."""

    def __new__(cls, size: int) -> "_Reserve":
        return np.empty(size, np.uint32).view(cls)


def _window(reserve: _Reserve, span: slice) -> np.ndarray:
    """reserve[span] as a plain ndarray whose base is of its own size."""
    return reserve[span].view(np.ndarray)


def _reserve_of(part: np.ndarray) -> _Reserve | None:
    """The whole `_Reserve` that `part` is a window of (through its chain of bases), or None."""
    base = part.base
    while isinstance(base, np.ndarray) and not isinstance(base, _Reserve):
        base = base.base
    while isinstance(base, _Reserve) and isinstance(base.base, _Reserve):
        base = base.base
    return base if isinstance(base, _Reserve) else None


def stacked_counts(batches: list[scipy.sparse.csr_array]) -> scipy.sparse.csr_array:
    """Batches of counts of consecutive views, (B_i, F) each, as one sparse (V, F) array,
    equal to scipy.sparse.vstack's of them, dtypes and all; without a copy of their non-zeros
    where each batch's lie right after the batch before's in one reserve (`HostCounts`) and
    the indices fit int32 (the result then holds that memory, and the batches share it)."""
    nonzeros = sum(batch.nnz for batch in batches)
    if batches and max(nonzeros, batches[0].shape[1]) < 2**31:
        data = _joined([batch.data for batch in batches])
        indices = _joined([batch.indices for batch in batches])
        if data is not None and indices is not None and indices.dtype == np.int32:
            indptr = np.zeros(sum(batch.shape[0] for batch in batches) + 1, np.int32)
            np.cumsum(np.concatenate([np.diff(batch.indptr) for batch in batches]),
                      out=indptr[1:])
            return scipy.sparse.csr_array((data, indices, indptr),
                                          shape=(len(indptr) - 1, batches[0].shape[1]))
    return scipy.sparse.vstack(batches, format="csr")  # csr_array blocks stack to one


def _joined(parts: list[np.ndarray]) -> np.ndarray | None:
    """The 1-D `parts` as one array without a copy, where the non-empty ones are windows of
    one `_Reserve`, one right after another, of one dtype; else None."""
    parts = [part for part in parts if len(part)]
    reserve = _reserve_of(parts[0]) if parts else None
    if reserve is None:
        return None
    dtype = parts[0].dtype
    start = address = parts[0].__array_interface__["data"][0]
    for part in parts:
        if (_reserve_of(part) is not reserve or part.dtype != dtype
                or not part.flags.c_contiguous or part.__array_interface__["data"][0] != address):
            return None
        address += part.nbytes
    first = (start - reserve.__array_interface__["data"][0]) // reserve.itemsize
    return _window(reserve, slice(first, first + (address - start) // reserve.itemsize)
                   ).view(dtype)


def _decoded(words: np.ndarray, dtype: np.dtype) -> np.ndarray:
    """Count words as a(v, o): pixel counts, and areas in pixels where SUBPIXEL_FLAG is set
    (scaled by a power of two, so exactly the word's value rounded once to `dtype`)."""
    counts = (words & np.uint32(SUBPIXEL_FLAG - 1)).astype(dtype)
    exponent = (words >> 31).view(np.int32) * -AREA2_BITS     # the flag is the top bit
    return np.ldexp(counts, exponent, out=counts)


def coverage(vertices: np.ndarray, faces: np.ndarray, eyes: np.ndarray, target: np.ndarray,
             fovy: float, resolution: tuple[int, int], *, orthographic: bool = False,
             subpixel: bool = True, device: str | None = None,
             progress: Progress | None = None) -> scipy.sparse.csr_array:
    """Counts a(v, o) of every face o in every view v, a sparse (V, F) array: pixels, and the
    visible projected area in pixels of faces under 4 pixels when `subpixel` (float32, or
    float64 above 2^24 pixels per image); uint32 pixel counts without.

    eyes (V, 3) and target (3,) in mesh units, fovy in radians, resolution (W, H) in pixels.
    """
    vertices, faces = checked_mesh(vertices, faces)
    cameras = _checked_cameras(eyes, target, fovy, resolution, orthographic)
    return Rasteriser(vertices, faces, cameras, device, subpixel).counts(progress)


def item_buffers(vertices: np.ndarray, faces: np.ndarray, cameras: Cameras, *,
                 device: str | None = None) -> np.ndarray:
    """Index of the face each pixel sees, (V, H, W) int64 with -1 for background."""
    vertices, faces = checked_mesh(vertices, faces)
    rasteriser = Rasteriser(vertices, faces, cameras, device, subpixel=False)  # centres only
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
    return Cameras(eyes, target, float(fovy), checked_resolution(resolution),
                   checked_flag("orthographic", orthographic))
