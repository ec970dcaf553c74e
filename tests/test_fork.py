"""A process forked after its parent computed is told why it cannot, rather than hanging
(issue 11, item 12): PoCL's worker threads stay in the parent, and no new context in the child
gets them back. A spawned child computes as usual (test_coverage runs one)."""
from __future__ import annotations

import multiprocessing

import numpy as np

import shapes
import vbao_mesh

SMALL = dict(viewpoints=12, resolution=(64, 48))
TIMEOUT_S = 30  # a hang fails the test instead of blocking the suite


def _child(queue) -> None:
    try:
        queue.put(vbao_mesh.compute(*shapes.cube(), **SMALL).counts().toarray())
    except BaseException as error:  # noqa: BLE001 - reported to the parent, which fails
        queue.put(repr(error))


def test_a_forked_child_gets_a_clear_error_instead_of_a_hang():
    expected = vbao_mesh.compute(*shapes.cube(), **SMALL).counts().toarray()
    context = multiprocessing.get_context("fork")
    queue = context.Queue()
    child = context.Process(target=_child, args=(queue,))
    child.start()
    try:
        got = queue.get(timeout=TIMEOUT_S)
    except Exception:  # queue.Empty: the child hangs
        got = f"no answer within {TIMEOUT_S} s"
    finally:
        child.join(5)
        if child.is_alive():
            child.kill()
            child.join()
    assert isinstance(got, str) and "RuntimeError" in got and "'spawn'" in got, got
    np.testing.assert_array_equal(vbao_mesh.compute(*shapes.cube(), **SMALL).counts().toarray(),
                                  expected)  # the parent still works
