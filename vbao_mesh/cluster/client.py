"""A `distributed.Client`: of an existing cluster, or of a `LocalCluster` sized to this machine.

Local workers are processes with one thread each (the GIL-bound parts of a file, reading,
pymeshlab's filters, writing, run side by side), and each worker's PoCL gets an equal share of
the cores, so the workers together use every core once. They are started with the `spawn`
method: no worker inherits this process's OpenCL runtime, and keep their temporary files in a
folder of the run's, removed once they are stopped. They start with SIGINT blocked, so a
terminal's Ctrl-C is this process's alone to act on, while they start too (`started_cluster`).

Every contact with an existing scheduler is bounded by $VBAO_SCHEDULER_TIMEOUT seconds
(`contact_seconds`): the connect and its handshake, the wait for a first worker, and any wait
for tasks while the cluster has no worker.
"""
from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import json
import logging
import multiprocessing.resource_tracker
import os
import signal
import tempfile
import threading
import time
import types
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import CancelledError
from pathlib import Path

import dask.config
from distributed import Client, Future, LocalCluster, wait
from distributed.comm import connect

from .. import settings

TIMEOUT_VARIABLE = "VBAO_SCHEDULER_TIMEOUT"  # the environment's bound, seconds
MAX_SCHEDULER_FILE_BYTES = 1 << 16
POLL_SECONDS = 1.0  # how often a wait for tasks asks whether any worker is left
STARTER_POLL_SECONDS = 0.02  # how often an interrupted start looks for workers to kill
STARTER_STOP_SECONDS = 10.0  # how long it waits for the start to give up, its workers killed
CANCEL_SECONDS = 2.0  # how long an interrupted handshake may take to end
CONTACT_ERRORS = (OSError, ValueError, TypeError, asyncio.TimeoutError)  # a contact failed
HELD_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)  # what `vbao` takes as interrupts


def contact_seconds() -> float:
    """How long any contact with an existing scheduler may take, in seconds: connecting,
    its handshake, waiting for a first worker, and a batch's wait with no worker left;
    $VBAO_SCHEDULER_TIMEOUT (`settings.SETTINGS` holds its default)."""
    return settings.seconds(TIMEOUT_VARIABLE)


def scheduler_address(scheduler: str) -> str:
    """The address `scheduler` names: itself, or the "address" of the JSON file `dask
    scheduler --scheduler-file` writes (a name ending .json), read at once: a missing file is
    an error, not a wait for it to appear."""
    if Path(scheduler).suffix.lower() != ".json":
        return scheduler
    try:
        with open(scheduler, "rb") as file:
            data = file.read(MAX_SCHEDULER_FILE_BYTES + 1)
    except OSError as error:
        raise ValueError(f"{scheduler}: cannot read the scheduler file "
                         f"({error.strerror})") from None
    try:
        address = json.loads(data)["address"] if len(data) <= MAX_SCHEDULER_FILE_BYTES else None
    except (ValueError, TypeError, KeyError, IndexError):
        address = None
    if not isinstance(address, str) or not address:
        raise ValueError(f"{scheduler}: not a Dask scheduler file (a JSON object with an "
                         "\"address\")")
    return address


def answered(address: str, seconds: float) -> None:
    """ValueError unless a Dask scheduler at `address` completes a handshake in `seconds`:
    Dask bounds the TCP connect but not the handshake after it, and a listener that never
    speaks would hold the client for ever."""
    async def handshake() -> None:
        comm = await asyncio.wait_for(connect(address, timeout=seconds), seconds)
        await comm.close()
    loop = asyncio.new_event_loop()
    # the handshake's end is said by the ValueError, or by the interrupt that stopped it
    loop.set_exception_handler(lambda loop, context: None)
    task = loop.create_task(handshake())
    try:
        loop.run_until_complete(task)
    except CONTACT_ERRORS as error:
        raise unanswered(address, seconds, error) from None
    finally:   # interrupted (Ctrl-C, SIGTERM): the task ends here, at once
        cancelled(loop, task)
        loop.close()


def cancelled(loop: asyncio.AbstractEventLoop, task: asyncio.Task) -> None:
    """Cancel `task` and run `loop` until it ends, cancelling it again while it goes on: a
    cancellation that lands just as an awaited step completes can be lost (Python 3.11's
    asyncio.wait_for then returns the step's result), and the handshake would wait out its
    whole bound. A task still going after CANCEL_SECONDS is left to the loop's close."""
    deadline = time.monotonic() + CANCEL_SECONDS
    while not task.done() and time.monotonic() < deadline:
        task.cancel()
        with contextlib.suppress(BaseException):
            loop.run_until_complete(asyncio.wait([task], timeout=STARTER_POLL_SECONDS))


def unanswered(address: str, seconds: float, error: Exception) -> ValueError:
    """The one line for a scheduler that did not answer: its address, the bound, why."""
    return ValueError(f"the Dask scheduler {address} did not answer in {seconds:g} s "
                      f"({str(error) or type(error).__name__})")


def workers(client: Client, patience: float) -> int:
    """How many workers the scheduler has, asked with a bound of `patience` seconds."""
    try:
        identity = client.sync(asyncio.wait_for, client.scheduler.identity(n_workers=-1),
                               patience)
    except (OSError, asyncio.TimeoutError, CancelledError, RuntimeError) as error:
        # RuntimeError: Dask's connection pool, when the scheduler dies as it reconnects
        # ("Cannot change state of expiring Timeout", distributed 2026.11 on Python 3.11)
        raise unanswered(client.scheduler.address, patience, error) from None
    return len(identity.get("workers", {}))


def first_done(client: Client, futures: Iterable[Future], patience: float) -> set[Future]:
    """The futures of `futures` done once one is. ValueError once the cluster has had no
    worker for `patience` seconds, or its scheduler does not answer in that time; Dask's
    CancelledError when the scheduler is lost (every future cancelled)."""
    futures, last_worker = list(futures), time.monotonic()
    while True:
        try:
            return wait(futures, timeout=min(patience, POLL_SECONDS),
                        return_when="FIRST_COMPLETED").done
        except TimeoutError:
            if workers(client, patience):
                last_worker = time.monotonic()
            elif time.monotonic() - last_worker > patience:
                raise ValueError(f"the Dask scheduler {client.scheduler.address} has had no "
                                 f"worker for {patience:g} s") from None


def default_workers() -> int:
    """Local workers: one per core."""
    return os.cpu_count() or 1


def pocl_environment(workers: int) -> dict[str, str]:
    """Environment giving each of `workers` local workers an equal share of the cores as PoCL
    compute units (PoCL 3 reads the first name, later versions the second)."""
    share = str(max(1, (os.cpu_count() or 1) // workers))
    return {"POCL_MAX_PTHREAD_COUNT": share, "POCL_CPU_MAX_CU_COUNT": share}


@contextlib.contextmanager
def interrupts_held(now: bool = True, meanwhile: Callable[[], None] | None = None
                    ) -> Iterator[types.SimpleNamespace]:
    """Ctrl-C, SIGTERM and SIGHUP arriving while the block holds them take effect as it ends
    (each is raised again then, to its handler as it was), not in its midst: for steps that
    must not be split, such as making a folder and registering its removal. It holds them
    from the start, or with `now=False` from the moment the block sets `.now = True` on what
    it is given (a store, which no signal can split, where a call could be); till then they
    take effect at once. `meanwhile`, if given, runs at each held arrival, to hasten a wait in
    the block. Python runs signal handlers in the main thread only; in another thread the
    block runs as it is."""
    held = types.SimpleNamespace(now=now)
    if threading.current_thread() is not threading.main_thread():
        yield held
        return
    saved = {number: signal.getsignal(number) for number in HELD_SIGNALS}
    saved = {number: handler for number, handler in saved.items() if handler is not None}
    arrived: list[int] = []
    ended = False

    def hold(number: int, frame) -> None:
        if held.now and not ended:
            arrived.append(number)
            if meanwhile is not None:
                meanwhile()
        elif not ended and callable(saved[number]):   # not held yet: as it was
            saved[number](number, frame)
        else:   # the block has ended, its handlers not all back yet (or a default action)
            signal.signal(number, saved[number])
            signal.raise_signal(number)
    try:
        for number in saved:
            signal.signal(number, hold)
        yield held
    finally:
        ended = True   # one store: from here on a signal takes effect at once
        for number, handler in saved.items():
            signal.signal(number, handler)
        for number in arrived:
            signal.raise_signal(number)


def private_folder(stack: contextlib.ExitStack) -> str:
    """A new folder `vbao-batch-*` in the temporary directory, removed as `stack` closes.
    Made with interrupts held until its removal is registered: an interrupt the instant the
    folder exists cannot leave it behind."""
    with interrupts_held():
        return stack.enter_context(tempfile.TemporaryDirectory(prefix="vbao-batch-"))


def started_cluster(workers: int, private: str, stack: contextlib.ExitStack) -> LocalCluster:
    """A LocalCluster of `workers` spawned processes, one thread each, keeping their
    temporary files in the folder `private`, closed as `stack` closes (that registered with
    interrupts held, so one as the start ends cannot leave it open); an interrupt while it
    starts (Ctrl-C, or SIGTERM and SIGHUP made KeyboardInterrupt) kills the processes spawned
    so far and is raised.

    It starts in a thread of its own with SIGINT blocked, a mask that every thread it makes
    and every worker process inherits: a terminal's Ctrl-C goes to every process of its
    group, and only this process acts on it (cancel, then stop the workers), in the calling
    thread, which waits for the start meanwhile."""
    made: concurrent.futures.Future = concurrent.futures.Future()
    gate, began, given_up = threading.Lock(), threading.Event(), threading.Event()

    def start() -> None:
        signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
        with gate:   # an interrupt before this thread began: it starts nothing
            if given_up.is_set():
                return
            began.set()
        try:
            made.set_result(LocalCluster(
                n_workers=workers, threads_per_worker=1, processes=True,
                dashboard_address=None, silence_logs=logging.ERROR, local_directory=private,
                env={**pocl_environment(workers), "TMPDIR": private}))
        except BaseException as error:  # noqa: BLE001 - raised again in the waiting thread
            made.set_exception(error)
    # multiprocessing's resource tracker, when it starts, unblocks SIGINT in the thread that
    # started it: started here first, it leaves the cluster's threads as they are
    multiprocessing.resource_tracker.ensure_running()
    others = set(multiprocessing.active_children())
    registered = False
    try:
        threading.Thread(target=start, name="vbao local cluster start", daemon=True).start()
        cluster = made.result()
        with interrupts_held():
            stack.push(cluster)   # its __exit__ closes it; LocalCluster is started on return
            registered = True
        return cluster
    except KeyboardInterrupt:
        if registered:   # the stack closes it
            raise
        while True:   # the thread has begun (and is waited for), or never will
            with contextlib.suppress(KeyboardInterrupt):
                with gate:
                    if not began.is_set():
                        given_up.set()
                break
        if began.is_set():
            abandoned(made, others)
        raise


def abandoned(made: concurrent.futures.Future, others: set) -> None:
    """After an interrupt of a local cluster's start, whose end `made` will hold: kill the
    worker processes it spawns (every child process not in `others`) until it gives up, for
    at most STARTER_STOP_SECONDS, and stop the cluster if it had started meanwhile. A second
    interrupt meanwhile is the same one."""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)  # its failed start is no news
    deadline = time.monotonic() + STARTER_STOP_SECONDS
    while not made.done() and time.monotonic() < deadline:
        with contextlib.suppress(KeyboardInterrupt):
            for process in set(multiprocessing.active_children()) - others:
                process.kill()
            concurrent.futures.wait([made], timeout=STARTER_POLL_SECONDS)
    if made.done() and made.exception() is None:
        stop_at_once(made.result())
        made.result().close()


def stop_at_once(cluster: LocalCluster) -> None:
    """Kill the local workers' processes, not to be restarted: the task a worker was running
    when interrupted must not land its output afterwards. (Its staging folder stays; the
    caller removes it once the cluster has closed.)"""
    logging.getLogger("distributed").setLevel(logging.CRITICAL)  # nannies telling of it: no news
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
    # a callback that fails in Dask's event loop (its own, on an interrupt: distributed's
    # sync() cancels a future it may not have made yet) is not the user's news either
    logging.getLogger("tornado.application").setLevel(logging.CRITICAL)
    if scheduler is None:
        workers = workers or default_workers()
        stack, started = contextlib.ExitStack(), []
        with interrupts_held(now=False, meanwhile=lambda: [stop_at_once(cluster)
                                                           for cluster in started]) as held:
            try:
                # the workers' temporary files (private read folders, Dask's scratch space)
                # go in a folder of this run's, removed after they are stopped, even killed
                private = private_folder(stack)
                # spawned, whatever the user's Dask configuration says: PoCL's threads do
                # not survive a fork, and a worker must build its own OpenCL runtime
                with dask.config.set({"distributed.worker.multiprocessing-method": "spawn",
                                      "temporary-directory": private}):
                    started.append(started_cluster(workers, private, stack))
                client = stack.enter_context(Client(started[0]))
                try:
                    yield client
                except KeyboardInterrupt:
                    held.now = True
                    stop_at_once(started[0])
                    raise
            finally:
                # the client, the cluster, then the folder, all of them and in that order:
                # from this store on, an interrupt (a second Ctrl-C) stops the workers at
                # once instead of splitting the teardown, and is raised when it is done
                held.now = True
                stack.close()
        return
    # what went wrong is said in one line by the caller, not logged by Dask as it happens
    for name in ("distributed", "distributed.client"):   # Dask's own logging levels
        logging.getLogger(name).setLevel(logging.CRITICAL)
    address = scheduler_address(scheduler)
    seconds = contact_seconds()
    answered(address, seconds)
    try:
        client = Client(address, timeout=seconds)
    except CONTACT_ERRORS as error:
        raise unanswered(address, seconds, error) from None
    with client:
        try:
            client.wait_for_workers(1, timeout=seconds)
        except CONTACT_ERRORS:
            raise ValueError(f"the Dask scheduler {address} has no workers (none joined in "
                             f"{seconds:g} s)") from None
        yield client
