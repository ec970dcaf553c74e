"""Many meshes on a cluster: one task per (input, output) pair, run where a worker reads and
writes the files itself (only paths and small records pass through the scheduler). Records come
back as tasks finish, to the coordinator alone."""
from __future__ import annotations

import collections
import functools
import time
from collections.abc import Callable
from concurrent.futures import CancelledError
from pathlib import Path

from distributed import Client, Future, get_worker

from .client import first_done, workers

Work = Callable[[str, str], dict]  # (input, output) paths -> what the run found
TASKS_PER_WORKER = 4  # tasks submitted ahead per worker
RECORD = ("input", "output", "status", "error", "seconds", "faces", "worker")  # first keys


def record_of(work: Work, source: str, target: str) -> dict:
    """On a worker: run work(source, target); its record with status "ok" or "failed" (and
    the error), the wall seconds of the whole task and the worker's address. No exception of
    one input escapes to stop the others."""
    start = time.perf_counter()
    try:
        found, error = work(source, target), None
    except Exception as failure:  # noqa: BLE001 - every failure becomes the input's record
        found = {}
        error = str(failure) if isinstance(failure, ValueError) else (
            f"{type(failure).__name__}: {failure}")
    error = error or found.get("error")
    return {"status": "failed" if error else found.get("status", "ok"), "error": error,
            "seconds": time.perf_counter() - start, "faces": found.get("faces"),
            "worker": get_worker().address,
            **{key: value for key, value in found.items() if key not in RECORD}}


def convert_all(client: Client, pairs: list[tuple[Path, Path]], work: Work,
                finished: Callable[[dict], None], patience: float) -> None:
    """Run `work` on every (input, output) pair as one task each on the workers of `client`
    and call finished(record) with each pair's record (input, output, status, error, seconds,
    faces, worker, then what `work` found) as it comes back; paths go to the workers
    absolute. Tasks are submitted as others finish, TASKS_PER_WORKER per worker ahead, so the
    scheduler holds a window of the inputs, not all. ValueError once the cluster has had no
    worker for `patience` seconds, or its scheduler does not answer in that time or is lost
    (every task submitted recorded first, as lost). Stopped, every task not yet done is
    cancelled."""
    task = functools.partial(record_of, work)
    waiting = collections.deque(pairs)
    pair_of: dict[str, tuple[Path, Path]] = {}
    running: dict[Future, None] = {}   # in the order submitted

    def submit(count: int) -> None:
        for _ in range(min(count, len(waiting))):
            source, target = pair = waiting.popleft()
            future = client.submit(task, str(source.absolute()), str(target.absolute()),
                                   pure=False)
            pair_of[future.key] = pair
            running[future] = None

    def given_up(reason: str, lost: str) -> ValueError:
        """Every task submitted recorded as lost (`lost` says how), in the order submitted;
        the line that ends the batch."""
        for future in list(running):
            del running[future]
            finished(outcome(future, *pair_of.pop(future.key), lost=lost))
        return ValueError(f"{reason}; {len(waiting)} inputs not started (--resume runs them)")

    submit(TASKS_PER_WORKER * max(1, workers(client, patience)))
    try:
        while running:
            try:
                done = first_done(client, running, patience)
            except CancelledError:   # every future cancelled: the scheduler was lost
                raise given_up(f"lost the Dask scheduler {client.scheduler.address}",
                               " with the scheduler") from None
            except ValueError as error:   # no worker for `patience` s, or no answer
                raise given_up(str(error), f": {error}") from None
            for future in done:
                del running[future]
                submit(1)
                finished(outcome(future, *pair_of.pop(future.key)))
    finally:
        client.cancel(list(running))


def outcome(future: Future, source: Path, target: Path,
            lost: str = " with its worker or the scheduler") -> dict:
    """The record of a task that ended, or was given up: what it returned, its error, or that
    it was lost (`lost` says how)."""
    shown = {"input": str(source), "output": str(target)}
    if future.status == "finished":
        return {**shown, **future.result()}
    failure = future.exception() if future.status == "error" else None
    error = (f"{type(failure).__name__}: {failure}" if failure is not None else
             f"the task was lost{lost}")
    return {**shown, "status": "failed", "error": error, "seconds": None, "faces": None,
            "worker": None}
