"""One mesh's views split into spans that a cluster's workers rasterise. The mesh goes to every
worker once (scattered, then kept on the device by each worker's rasteriser), each span's pixel
counts come back as a sparse CSR block, and the blocks are read in view order: `compute` takes
them where it would take the local rasteriser's batches, so kept or streamed, the result equals
the local one bit for bit."""
from __future__ import annotations

import threading
import uuid
from collections.abc import Iterator

import numpy as np
import scipy.sparse
from distributed import Client

from ..engine.cameras import Cameras
from ..engine.channel import BLOCK_VIEWS
from ..engine.raster import Progress, Rasteriser

SPANS_PER_WORKER = 4  # spans each worker gets on average: late spans balance uneven workers


def view_spans(views: int, workers: int) -> list[slice]:
    """Consecutive spans of `views`, about SPANS_PER_WORKER per worker, whole blocks of the
    channel's BLOCK_VIEWS views where spans are longer than one."""
    size = -(-views // max(1, SPANS_PER_WORKER * workers))
    if size > BLOCK_VIEWS:
        size = -(-size // BLOCK_VIEWS) * BLOCK_VIEWS
    return [slice(first, min(first + size, views)) for first in range(0, views, size)]


class SplitViews:
    """The rasteriser's `count_batches` on the workers of `client`; a context that, closed,
    drops what the workers keep of the mesh.

    vertices (N, 3) float64 and faces (F, 3) uint32 as `checked_mesh` returns them.
    """

    def __init__(self, client: Client, vertices: np.ndarray, faces: np.ndarray,
                 cameras: Cameras, device: str | None = None):
        self.client, self.cameras, self.device = client, cameras, device
        self.job = uuid.uuid4().hex
        self.mesh = client.scatter([vertices, faces], broadcast=True, hash=False)
        self.device_name = ""

    def __enter__(self) -> "SplitViews":
        return self

    def __exit__(self, *exception) -> None:
        self.client.cancel(self.mesh)
        self.client.run(_forget, self.job)

    def count_batches(self, progress: Progress | None = None) -> Iterator[scipy.sparse.csr_array]:
        """Per span of views, in view order, its pixel counts, a sparse (B, F) uint32 array;
        progress(views_done, views_total) as they come. A span's result stays on its worker
        until read."""
        views = len(self.cameras.eyes)
        spans = view_spans(views, len(self.client.scheduler_info()["workers"]))
        futures = [self.client.submit(_span_counts, self.job, *self.mesh, self.cameras,
                                      self.device, span, key=f"vbao-views-{span.start}-"
                                      f"{uuid.uuid4().hex}") for span in spans]
        done = 0
        try:
            while futures:
                block, self.device_name = futures.pop(0).result()
                done += block.shape[0]
                if progress is not None:
                    progress(done, views)
                yield block
        finally:
            self.client.cancel(futures)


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
        batches = list(rasteriser.count_batches(views=span))
        return scipy.sparse.vstack(batches, format="csr"), rasteriser.device_name


def _forget(job: str) -> None:
    """On a worker: drop the rasteriser of `job`, if it holds one."""
    with _lock:
        _rasterisers.pop(job, None)
