"""A streamed run's view measures (VMI, I(V, O), PMI(v)) come from a second pass over the views,
made only when they are first read (issue 34): a run used for its map (ao_face, ao_vertex, PMI,
p(o)) rasterises the views once, and the measures read later are the kept run's, bit for bit."""
from __future__ import annotations

import contextlib
import gc
import pickle
import threading
import time
import weakref

import numpy as np
import pymeshlab
import pytest

import shapes
import vbao_mesh
from vbao_mesh.cli import progress as cli_progress
from vbao_mesh.cli.main import build_parser
from vbao_mesh.engine import api, raster
from vbao_mesh.meshlab import filter as meshlab_filter

OPTIONS = dict(viewpoints=42, resolution=(64, 48))
VIEW_MEASURES = ("vmi", "pmi_v", "mi")
MAP = ("ao_face", "pmi", "p_o", "p_v", "a_v", "seen")


@pytest.fixture(scope="module")
def soup():
    return shapes.triangle_soup(60, seed=4)


@pytest.fixture(scope="module")
def kept(soup):
    return vbao_mesh.compute(*soup, keep_counts=True, **OPTIONS)


@pytest.fixture
def second_passes(monkeypatch):
    """The rasteriser passes made for view sums (the second pass): one entry per pass, the
    rasteriser that made it."""
    made = []
    view_sums = raster.Rasteriser.view_sums

    def spy(self, *args, **kwargs):
        made.append(weakref.ref(self))
        return view_sums(self, *args, **kwargs)

    monkeypatch.setattr(raster.Rasteriser, "view_sums", spy)
    return made


def assert_same_view_measures(got, want):
    for name in VIEW_MEASURES:
        np.testing.assert_array_equal(getattr(got, name), getattr(want, name), err_msg=name)
    assert got.best_view == want.best_view


def test_a_streamed_run_used_for_its_map_rasterises_the_views_once(soup, kept, second_passes):
    streamed = vbao_mesh.compute(*soup, keep_counts=False, **OPTIONS)
    for name in MAP:
        np.testing.assert_array_equal(getattr(streamed, name), getattr(kept, name), err_msg=name)
    np.testing.assert_array_equal(streamed.ao_vertex(2), kept.ao_vertex(2))
    assert streamed.unseen_faces == kept.unseen_faces
    assert list(streamed.blind_views) == list(kept.blind_views)
    repr(streamed)
    assert second_passes == []


@pytest.mark.parametrize("importance", [None, np.linspace(0.5, 2.0, 42)], ids=["area", "weights"])
def test_view_measures_read_after_a_streamed_run_are_the_kept_ones_bit_for_bit(
        soup, second_passes, importance):
    kept = vbao_mesh.compute(*soup, importance=importance, keep_counts=True, **OPTIONS)
    streamed = vbao_mesh.compute(*soup, importance=importance, keep_counts=False, **OPTIONS)
    assert_same_view_measures(streamed, kept)
    assert len(second_passes) == 1        # made once, on the first read, for all three
    assert_same_view_measures(streamed, kept)
    assert len(second_passes) == 1


def test_a_kept_run_makes_no_second_pass(soup, kept, second_passes):
    again = vbao_mesh.compute(*soup, keep_counts=True, **OPTIONS)
    assert_same_view_measures(again, kept)
    assert second_passes == []


def test_the_second_pass_lets_the_rasteriser_go_once_made(soup, kept, second_passes):
    """Until the view measures are read, a streamed result holds its rasteriser (the mesh on
    the device) and the first pass's marks; once they are made, neither."""
    streamed = vbao_mesh.compute(*soup, keep_counts=False, **OPTIONS)
    streamed.vmi
    gc.collect()
    assert len(second_passes) == 1 and second_passes[0]() is None
    assert_same_view_measures(streamed, kept)


def test_a_pickled_streamed_result_carries_its_view_measures(soup, kept, second_passes):
    """Pickling (Dask sends results so) makes the second pass first: the copy holds values,
    not the rasteriser, and needs no device."""
    streamed = vbao_mesh.compute(*soup, keep_counts=False, **OPTIONS)
    copy = pickle.loads(pickle.dumps(streamed))
    assert len(second_passes) == 1
    assert_same_view_measures(copy, kept)
    assert_same_view_measures(streamed, kept)
    assert len(second_passes) == 1


def test_view_measures_read_later_ignore_what_the_caller_changed_since(soup, kept):
    """The second pass reads none of the caller's arrays: neither the mesh given to compute nor
    the result's own arrays, changed in place before the measures are read."""
    vertices, faces = (array.copy() for array in soup)
    streamed = vbao_mesh.compute(vertices, faces, keep_counts=False, **OPTIONS)
    vertices *= 2.0
    faces[:] = faces[::-1]
    for name in ("p_v", "p_o", "pmi", "a_v"):
        getattr(streamed, name)[:] = 0.0
    assert_same_view_measures(streamed, kept)


def test_an_interrupted_second_pass_is_made_again_on_the_next_read(soup, kept, monkeypatch):
    streamed = vbao_mesh.compute(*soup, keep_counts=False, **OPTIONS)
    read_sums = raster.Rasteriser._read_sums
    interrupted = []

    def interrupt_once(self, *args, **kwargs):   # Ctrl-C with the first batch launched
        if not interrupted:
            interrupted.append(True)
            raise KeyboardInterrupt
        return read_sums(self, *args, **kwargs)

    monkeypatch.setattr(raster.Rasteriser, "_read_sums", interrupt_once)
    with pytest.raises(KeyboardInterrupt):
        streamed.pmi_v
    assert_same_view_measures(streamed, kept)


def test_threads_that_read_the_view_measures_at_once_share_one_second_pass(soup, kept,
                                                                          second_passes):
    streamed = vbao_mesh.compute(*soup, keep_counts=False, **OPTIONS)
    read = []
    threads = [threading.Thread(target=lambda: read.append(streamed.vmi)) for _ in range(3)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert len(second_passes) == 1 and len(read) == 3
    for vmi in read:
        np.testing.assert_array_equal(vmi, kept.vmi)


def test_a_streamed_run_reports_progress_over_its_one_pass(soup, second_passes):
    """compute's progress counts the views once; the second pass, made after compute returned,
    calls no callback of compute's."""
    calls = []
    streamed = vbao_mesh.compute(*soup, keep_counts=False, progress=lambda *c: calls.append(c),
                                 **OPTIONS)
    assert calls[-1] == (42, 42)
    done = [d for d, _ in calls]
    assert done == sorted(done) and {total for _, total in calls} == {42}
    streamed.vmi
    assert calls[-1] == (42, 42) and len(second_passes) == 1


def test_the_filter_makes_a_streamed_runs_pass_with_its_progress_before_its_report(
        monkeypatch, second_passes):
    """The filter's report carries I(V, O) and the best view: a streamed run's second pass is
    made inside `apply`, with its progress, views V..2V of 2V as on a run that made it in
    compute (so `vbao ao`'s bar fills over both passes), before the report is read."""
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", 0)  # keep_counts=None streams at once
    calls, pending_at_summary = [], []
    summary = meshlab_filter.summary

    def spied_summary(result):
        pending_at_summary.append(result.channel.view_measures.pending)
        calls.append("summary")
        return summary(result)

    monkeypatch.setattr(meshlab_filter, "summary", spied_summary)
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*shapes.nested_cubes()))
    report = meshlab_filter.apply(meshset, viewpoints=42, resolution=(64, 48),
                                  progress=lambda *c: calls.append(c))
    assert pending_at_summary == [False] and len(second_passes) == 1
    assert calls[-1] == "summary" and calls[-2] == (84, 84)
    views = calls[:-1]
    assert {total for _, total in views} == {42, 84}
    assert [d for d, _ in views] == sorted(d for d, _ in views)
    assert [d for d, total in views if total == 84 and d < 42] == []  # the second pass from 42
    assert report["best_viewpoint"] == int(np.argmax(
        vbao_mesh.compute(*shapes.nested_cubes(), viewpoints=42, resolution=(64, 48),
                          keep_counts=True).pmi_v))


def test_the_filters_reported_seconds_include_a_streamed_runs_second_pass(monkeypatch):
    """The report's seconds are the run's: a pass made after compute returned counts too."""
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", 0)
    view_sums = raster.Rasteriser.view_sums

    def slow(self, *args, **kwargs):
        time.sleep(0.5)
        return view_sums(self, *args, **kwargs)

    monkeypatch.setattr(raster.Rasteriser, "view_sums", slow)
    results, summary = [], meshlab_filter.summary
    monkeypatch.setattr(meshlab_filter, "summary", lambda r: summary(results.append(r) or r))
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(*shapes.nested_cubes()))
    report = meshlab_filter.apply(meshset, **OPTIONS)
    assert report["seconds"] >= results[0].seconds + 0.5


@pytest.mark.parametrize("command, passes", [("sphere", 1), ("render", 0)])
def test_the_commands_bar_counts_the_second_pass_where_the_command_reads_view_measures(
        command, passes, monkeypatch, second_passes):
    """`vbao sphere` draws PMI(v): a streamed run's second pass is made inside the bar (views
    V..2V of 2V); `vbao render` of the default view reads the map alone and makes none."""
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", 0)
    calls = []

    @contextlib.contextmanager
    def recording_bar(enabled):
        yield lambda done, total: calls.append((done, total))

    monkeypatch.setattr(cli_progress, "progress_bar", recording_bar)
    args = build_parser().parse_args([command, "mesh.ply", "out.png", "--viewpoints", "42",
                                      "--resolution", "64x48"])
    result = cli_progress.computed(*shapes.nested_cubes(), args,
                                   view_measures=command == "sphere")
    assert len(second_passes) == passes and result.channel.view_measures.pending == (passes == 0)
    assert calls[-1] == ((84, 84) if passes else (42, 42))
