"""One mesh's views split into spans that a cluster's workers rasterise: the mesh is scattered
to every worker once, each span's pixel counts come back as a sparse CSR block, and the blocks
are stacked in view order, so the counts (and all that `compute` derives from them) equal the
local run's bit for bit."""
from __future__ import annotations

import threading
import uuid

import numpy as np
import scipy.sparse
from distributed import Client, as_completed

from ..engine.cameras import Cameras
from ..engine.raster import MAX_BATCH, Progress, Rasteriser

SPANS_PER_WORKER = 4  # spans each worker gets on average: late spans balance uneven workers


def view_spans(views: int, workers: int) -> list[slice]:
    """Consecutive spans of `views`, about SPANS_PER_WORKER per worker, whole launches of
    MAX_BATCH views where spans are longer than one launch."""
    size = -(-views // max(1, SPANS_PER_WORKER * workers))
    if size > MAX_BATCH:
        size = -(-size // MAX_BATCH) * MAX_BATCH
    return [slice(first, min(first + size, views)) for first in range(0, views, size)]


def split_counts(client: Client, vertices: np.ndarray, faces: np.ndarray, cameras: Cameras,
                 device: str | None = None, progress: Progress | None = None
                 ) -> tuple[scipy.sparse.csr_array, str]:
    """Pixel counts a(v, o) of every view, a sparse (V, F) uint32 array, rasterised on the
    workers of `client`, and the OpenCL device name they used.

    vertices (N, 3) float64 and faces (F, 3) uint32 as `checked_mesh` returns them;
    progress(views_done, views_total) as spans come back.
    """
    job = uuid.uuid4().hex
    shared_vertices, shared_faces = client.scatter([vertices, faces], broadcast=True, hash=False)
    spans = view_spans(len(cameras.eyes), len(client.scheduler_info()["workers"]))
    futures = {client.submit(_span_counts, job, shared_vertices, shared_faces, cameras, device,
                             span, key=f"vbao-views-{span.start}-{job}"): number
               for number, span in enumerate(spans)}
    blocks: list[scipy.sparse.csr_array | None] = [None] * len(spans)
    try:
        done = 0
        for future in as_completed(futures):
            block, device_name = future.result()
            blocks[futures[future]] = block
            done += block.shape[0]
            if progress is not None:
                progress(done, len(cameras.eyes))
    finally:
        client.cancel(list(futures))
        client.run(_forget, job)
    return scipy.sparse.vstack(blocks, format="csr"), device_name


_rasterisers: dict[str, Rasteriser] = {}  # this worker's rasteriser of the job it works on
_lock = threading.Lock()


def _span_counts(job: str, vertices: np.ndarray, faces: np.ndarray, cameras: Cameras,
                 device: str | None, span: slice) -> tuple[scipy.sparse.csr_array, str]:
    """On a worker: the counts of the views in `span`, on the rasteriser this worker keeps for
    `job` (the mesh goes to the device once per worker, not once per span)."""
    with _lock:
        rasteriser = _rasterisers.get(job)
        if rasteriser is None:
            _rasterisers.clear()
            rasteriser = _rasterisers[job] = Rasteriser(vertices, faces, cameras, device)
        return rasteriser.counts(views=span), rasteriser.rt.device_name


def _forget(job: str) -> None:
    """On a worker: drop the rasteriser of `job`, if it holds one."""
    with _lock:
        _rasterisers.pop(job, None)
