"""The channel's sums over blocks of sparse counts, in one pass over their non-zeros, on the
CPU's OpenCL device (kernels/channel.cl): the same bits whatever the number of cores, and on
a queue of their own, so that they run beside the rasteriser's batches. Each waits for its
kernel by polling (`Runtime.wait`), then reads the results back behind it."""
from __future__ import annotations

import threading

import numpy as np
import pyopencl as cl
import scipy.sparse

from .opencl import POCL_PLATFORM, Runtime, pocl_version
from .probe import runtime

FACE_RANGE = 1 << 14  # faces per work-item of add_block_sums
ONE = (1,)  # work-items per work-group: PoCL gives each core a share of the groups, where one
# group of all the work-items would run on one core while the others wait for it
_launching = threading.Lock()  # a kernel's arguments are set, then it is enqueued


def add_block_sums(a: np.ndarray, a_log_a: np.ndarray, indices: np.ndarray,
                   indptr: np.ndarray, t: np.ndarray, t_log_a_v: np.ndarray,
                   faces: np.ndarray, rt: Runtime | None = None) -> np.ndarray:
    """Add a CSR block's per-face sums into `faces` (F, 3) float64, C-contiguous:
    (t(v) a, t(v) log2(a_v) a, t(v) a log2 a) over its B views in order, from its counts `a`
    and their `a_log_a`, float64 per non-zero; return sum_o a log2 a per view (B,). The counts
    are positive and each view's `indices` sorted. On `rt`, by default `sums_runtime()`."""
    if not faces.flags.c_contiguous:
        raise ValueError("the per-face sums must be (F, 3), face by face in memory")
    rt = sums_runtime() if rt is None else rt
    views, n_faces = len(indptr) - 1, len(faces)
    ranges = max(1, -(-n_faces // FACE_RANGE))
    partials = np.empty((ranges, views))
    faces_buffer = cl.Buffer(rt.context, cl.mem_flags.READ_WRITE | cl.mem_flags.USE_HOST_PTR,
                             hostbuf=faces)
    partials_buffer = cl.Buffer(rt.context, cl.mem_flags.WRITE_ONLY, partials.nbytes)
    inputs = [_read_only(rt, x) for x in (np.ascontiguousarray(a, np.float64),
                                          np.ascontiguousarray(a_log_a, np.float64),
                                          _faces(indices), indptr.astype(np.uint64),
                                          np.ascontiguousarray(t, np.float64),
                                          np.ascontiguousarray(t_log_a_v, np.float64))]
    with _launching:
        ran = rt.kernels["add_block_sums"](rt.sums_queue, (ranges,), ONE, *inputs[:4],
                                           np.uint32(views), np.uint32(n_faces),
                                           np.uint32(FACE_RANGE), *inputs[4:], faces_buffer,
                                           partials_buffer)
    # the kernel writes into `faces` and reads the inputs where they lie: kept while it runs
    rt.wait(ran, "add_block_sums", holding=(faces, faces_buffer, inputs))
    mapped, _ = cl.enqueue_map_buffer(rt.sums_queue, faces_buffer, cl.map_flags.READ, 0,
                                      faces.shape, faces.dtype, is_blocking=True)  # done: no wait
    mapped.base.release()
    cl.enqueue_copy(rt.sums_queue, partials, partials_buffer)
    return partials.sum(axis=0)


def weighted_view_sums(counts: scipy.sparse.csr_array, per_face: np.ndarray,
                       rt: Runtime | None = None) -> np.ndarray:
    """(B, 2): per view of a (B, F) block, sum_o a(v, o) per_face[o], over its faces in order;
    per_face (F, 2) float64. On `rt`, by default `sums_runtime()`."""
    rt = sums_runtime() if rt is None else rt
    views = counts.shape[0]
    sums = np.empty((views, 2))
    data, indices, indptr = (_read_only(rt, x) for x in (
        np.ascontiguousarray(counts.data, np.float64), _faces(counts.indices),
        counts.indptr.astype(np.uint64)))
    sums_buffer = cl.Buffer(rt.context, cl.mem_flags.WRITE_ONLY, sums.nbytes)
    weights = _read_only(rt, np.ascontiguousarray(per_face, np.float64))
    with _launching:
        ran = rt.kernels["weighted_view_sums"](rt.sums_queue, (views,), ONE, data, indices,
                                               indptr, np.uint32(views), weights, sums_buffer)
    rt.wait(ran, "weighted_view_sums", holding=(data, indices, indptr, weights))
    cl.enqueue_copy(rt.sums_queue, sums, sums_buffer)   # behind the finished kernel
    return sums


def sums_runtime() -> Runtime:
    """The runtime of the default device where it is a PoCL, else of the newest PoCL that
    passes the self-test, whatever device rasterises: the sums are the same bits on every
    run, and on a CPU."""
    default = runtime()
    return default if pocl_version(default.device.platform) else runtime(POCL_PLATFORM)


def _faces(indices: np.ndarray) -> np.ndarray:
    """CSR face indices as uint32, without a copy where they are int32 (non-negative)."""
    if indices.dtype == np.int32 and indices.flags.c_contiguous:
        return indices.view(np.uint32)
    return indices.astype(np.uint32)


def _read_only(rt: Runtime, array: np.ndarray) -> cl.Buffer:
    if array.nbytes == 0:
        array = np.zeros(1, array.dtype)
    return cl.Buffer(rt.context, cl.mem_flags.READ_ONLY | cl.mem_flags.USE_HOST_PTR,
                     hostbuf=array)
