"""One mesh's views split into spans that a cluster's workers rasterise. The mesh goes to every
worker once (scattered, then kept on the device by each worker's rasteriser). Each span's pixel
counts come back as a sparse CSR block, read in view order, and `compute` takes them where it
would take the local rasteriser's batches: kept or streamed, the channel is computed here from
the same blocks in the same order, and the result equals the local one bit for bit."""
from __future__ import annotations

import collections
import threading
import uuid
from collections.abc import Iterator
from concurrent.futures import CancelledError

import numpy as np
import scipy.sparse
from distributed import Client

from ..engine.cameras import Cameras
from ..engine.channel import stacked_view_sums
from ..engine.raster import Progress, Rasteriser
from .client import contact_seconds, first_done

SPANS_PER_WORKER = 4  # spans each worker gets on average: late spans balance uneven workers
IN_FLIGHT = 2  # spans per worker submitted ahead of the one being read


def view_spans(views: int, workers: int) -> list[slice]:
    """Consecutive spans of `views`, about SPANS_PER_WORKER per worker."""
    size = -(-views // max(1, SPANS_PER_WORKER * workers))
    return [slice(first, min(first + size, views)) for first in range(0, views, size)]


class SplitViews:
    """The rasteriser's `count_batches` on the workers of `client`; a context that, closed,
    drops what the workers keep of the mesh.

    vertices (N, 3) float64 and faces (F, 3) uint32 as `checked_mesh` returns them. Counting
    raises ValueError when a span is lost with its worker or the scheduler, or the cluster has
    had no worker for $VBAO_SCHEDULER_TIMEOUT seconds (`client.contact_seconds`).
    """

    def __init__(self, client: Client, vertices: np.ndarray, faces: np.ndarray,
                 cameras: Cameras, device: str | None = None, subpixel: bool = True):
        self.client, self.cameras, self.device = client, cameras, device
        self.subpixel = subpixel
        self.job = uuid.uuid4().hex
        self.patience = contact_seconds()  # seconds without any worker before giving up
        self.mesh = client.scatter([vertices, faces], broadcast=True, hash=False)
        self.device_name = ""

    def __enter__(self) -> "SplitViews":
        return self

    def __exit__(self, *exception) -> None:
        self.client.cancel(self.mesh)
        self.client.run(_forget, self.job)

    def count_batches(self, progress: Progress | None = None, views: slice = slice(None)
                      ) -> Iterator[scipy.sparse.csr_array]:
        """Per span of the cameras' `views` (default all), in view order, its pixel counts, a
        sparse (B, F) array; progress(views_done, views_total) as they come."""
        first, last, _ = views.indices(len(self.cameras.eyes))
        spans = [slice(first + span.start, first + span.stop)
                 for span in view_spans(max(0, last - first), self._workers())]
        return self._in_order(spans, progress)

    def view_sums(self, per_face: np.ndarray, progress: Progress | None = None,
                  views: slice = slice(None)) -> np.ndarray:
        """(V, 2): per view of `views` (default all), sum_o a(v, o) per_face[o], from the counts
        of every span (the local rasteriser's `view_sums`, bit for bit)."""
        return stacked_view_sums(self.count_batches(progress, views), per_face)

    def _workers(self) -> int:
        return max(1, len(self.client.scheduler_info()["workers"]))

    def _in_order(self, spans: list[slice], progress: Progress | None = None
                  ) -> Iterator[scipy.sparse.csr_array]:
        """The counts of every span, made on the workers, in span order; at most IN_FLIGHT
        spans per worker submitted and not yet read, so that the workers' memory holds a few
        spans' counts."""
        waiting, futures = collections.deque(spans), collections.deque()
        views, done = sum(span.stop - span.start for span in spans), 0
        try:
            while waiting or futures:
                while waiting and len(futures) < IN_FLIGHT * self._workers():
                    span = waiting.popleft()
                    futures.append((span, self.client.submit(
                        _span_counts, self.job, *self.mesh, self.cameras, self.device,
                        self.subpixel, span,
                        key=f"vbao-views-{span.start}-{uuid.uuid4().hex}")))
                span, future = futures.popleft()
                try:
                    first_done(self.client, [future], self.patience)
                    result, self.device_name = future.result()
                except (CancelledError, OSError) as error:  # the scheduler or worker died
                    raise ValueError(f"the Dask cluster lost the views {span.start}-"
                                     f"{span.stop - 1}: a worker that held them or the mesh, "
                                     f"or the scheduler, died ({type(error).__name__})"
                                     ) from None
                done += span.stop - span.start
                if progress is not None:
                    progress(done, views)
                yield result
        finally:
            self.client.cancel([future for _, future in futures])


_rasterisers: dict[str, Rasteriser] = {}  # this worker's rasteriser of the job it works on
_lock = threading.Lock()


def _span_counts(job: str, vertices: np.ndarray, faces: np.ndarray, cameras: Cameras,
                 device: str | None, subpixel: bool, span: slice
                 ) -> tuple[scipy.sparse.csr_array, str]:
    """On a worker: the counts of the views in `span` and the device's name, on the rasteriser
    this worker keeps for `job` (the mesh goes to the device once per worker, not per span)."""
    with _lock:
        rasteriser = _rasterisers.get(job)
        if rasteriser is None:
            _rasterisers.clear()
            rasteriser = _rasterisers[job] = Rasteriser(vertices, faces, cameras, device,
                                                        subpixel)
        batches = list(rasteriser.count_batches(views=span))
        return scipy.sparse.vstack(batches, format="csr"), rasteriser.device_name


def _forget(job: str) -> None:
    """On a worker: drop the rasteriser of `job`, if it holds one."""
    with _lock:
        _rasterisers.pop(job, None)
