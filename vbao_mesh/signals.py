"""SIGTERM and SIGHUP stop a run as Ctrl-C does: inside `terminations_as_interrupts` they raise
KeyboardInterrupt, so that every wait ends and every clean-up runs (the command line wraps each
subcommand in it, and the writer of an output its staging); inside `interrupts_ignored`, Ctrl-C
waits for the block to end (the command line's answer to an interrupt)."""
from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Callable, Iterator
from typing import Union

TERMINATIONS = (signal.SIGTERM, signal.SIGHUP)
Handler = Union[Callable[[int, object], None], int]  # a function, or SIG_IGN / SIG_DFL


def terminations_as_interrupts() -> contextlib.AbstractContextManager[None]:
    """SIGTERM and SIGHUP raise KeyboardInterrupt inside the block (main thread only)."""
    return _handled({number: _interrupt for number in TERMINATIONS})


def interrupts_ignored() -> contextlib.AbstractContextManager[None]:
    """SIGINT (Ctrl-C) is ignored inside the block, so that a second Ctrl-C cannot break the
    answer to the first (main thread only)."""
    return _handled({signal.SIGINT: signal.SIG_IGN})


def terminated_by(interrupt: KeyboardInterrupt) -> signal.Signals | None:
    """The signal whose `terminations_as_interrupts` raised `interrupt`, or None (Ctrl-C)."""
    name = str(interrupt)
    return next((number for number in TERMINATIONS if number.name == name), None)


def _interrupt(number: int, frame) -> None:
    raise KeyboardInterrupt(signal.Signals(number).name)


@contextlib.contextmanager
def _handled(handlers: dict[int, Handler]) -> Iterator[None]:
    """`handlers` (signal number: handler) inside the block, and the handlers before them
    after it; in any thread but the main one (where Python takes no handlers) nothing."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    saved = {number: signal.signal(number, handler) for number, handler in handlers.items()}
    try:
        yield
    finally:
        for number, handler in saved.items():
            signal.signal(number, handler)
