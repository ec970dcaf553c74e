"""A `distributed.Client`: of an existing cluster, or of a `LocalCluster` sized to this machine.

Local workers are processes with one thread each (the GIL-bound parts of a file, reading,
pymeshlab's filters, writing, run side by side), and each worker's PoCL gets an equal share of
the cores, so the workers together use every core once. They are started with the `spawn`
method: no worker inherits this process's OpenCL runtime.
"""
from __future__ import annotations

import contextlib
import logging
import os
import signal
import threading
from collections.abc import Iterator
from pathlib import Path

import dask.config
from distributed import Client, LocalCluster

CONNECT_SECONDS = 10  # how long to wait for an existing scheduler


def default_workers() -> int:
    """Local workers: one per core."""
    return os.cpu_count() or 1


def pocl_environment(workers: int) -> dict[str, str]:
    """Environment giving each of `workers` local workers an equal share of the cores as PoCL
    compute units (PoCL 3 reads the first name, later versions the second)."""
    share = str(max(1, (os.cpu_count() or 1) // workers))
    return {"POCL_MAX_PTHREAD_COUNT": share, "POCL_CPU_MAX_CU_COUNT": share}


@contextlib.contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while worker processes start, which keeps them ignoring it: a terminal's
    Ctrl-C goes to every process of its group, and only this one should act on it (cancel, then
    stop the workers). A Ctrl-C in those seconds is lost."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


def stop_at_once(cluster: LocalCluster) -> None:
    """Kill the local workers' processes, not to be restarted: the task a worker was running
    when interrupted must not land its output afterwards. (Its staging folder stays; the
    caller removes it once the cluster has closed.)"""
    for nanny in list(cluster.workers.values()):
        nanny.close_gracefully()  # the nanny's word for "do not restart the worker"
        if nanny.pid:
            with contextlib.suppress(ProcessLookupError):
                os.kill(nanny.pid, signal.SIGKILL)


@contextlib.contextmanager
def cluster_client(scheduler: str | None = None, workers: int | None = None
                   ) -> Iterator[Client]:
    """A client of the scheduler at `scheduler` (an address such as tcp://host:8786, or the
    JSON file `dask scheduler --scheduler-file` wrote), else of a LocalCluster of `workers`
    processes (default one per core) that closes with the context; an existing cluster keeps
    its own workers."""
    if scheduler is None:
        workers = workers or default_workers()
        with contextlib.ExitStack() as stack:
            # spawned, whatever the user's Dask configuration says: PoCL's threads do not
            # survive a fork, and a worker must build its own OpenCL runtime
            with sigint_ignored(), dask.config.set(
                    {"distributed.worker.multiprocessing-method": "spawn"}):
                cluster = stack.enter_context(LocalCluster(
                    n_workers=workers, threads_per_worker=1, processes=True,
                    dashboard_address=None, silence_logs=logging.ERROR,
                    env=pocl_environment(workers)))
            client = stack.enter_context(Client(cluster))
            try:
                yield client
            except KeyboardInterrupt:
                stop_at_once(cluster)
                raise
        return
    where = ({"scheduler_file": scheduler} if Path(scheduler).suffix == ".json"
             else {"address": scheduler})
    try:
        client = Client(**where, timeout=CONNECT_SECONDS)
    except (OSError, ValueError, TypeError) as error:
        raise ValueError(f"cannot reach the Dask scheduler {scheduler} ({error})") from None
    with client:
        yield client
