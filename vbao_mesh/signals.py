"""SIGTERM and SIGHUP stop a run as Ctrl-C does: inside `terminations_as_interrupts` they raise
KeyboardInterrupt, so that every wait ends and every clean-up runs (the command line wraps each
subcommand in it, and the writer of an output its staging)."""
from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

TERMINATIONS = (signal.SIGTERM, signal.SIGHUP)


@contextlib.contextmanager
def terminations_as_interrupts() -> Iterator[None]:
    """SIGTERM and SIGHUP raise KeyboardInterrupt inside the block (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(number: int, frame) -> None:
        raise KeyboardInterrupt(signal.Signals(number).name)

    saved = {number: signal.signal(number, interrupt) for number in TERMINATIONS}
    try:
        yield
    finally:
        for number, handler in saved.items():
            signal.signal(number, handler)
