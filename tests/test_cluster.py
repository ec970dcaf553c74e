"""Dask: `vbao batch` on a real scheduler and two real worker processes writes, byte for byte,
what `vbao ao` writes; a bad input is reported, not fatal; an interrupted run leaves no partial
output and `--resume` finishes only what is missing; a view-split `compute` equals the local
one bit for bit."""
import contextlib
import functools
import itertools
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time
import types
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pymeshlab
import pytest

import shapes
import vbao_mesh
from vbao_mesh import cli
from vbao_mesh.cli.batch import expanded_inputs
from vbao_mesh.engine import api
from vbao_mesh.meshlab.meshfile import default_mesh_path, read_arrays

distributed = pytest.importorskip("distributed")

SAMPLES = Path(pymeshlab.__file__).parent / "tests" / "sample_meshes"
FAST = ["--viewpoints", "42", "--resolution", "160x120"]
DASK = Path(sys.executable).with_name("dask")  # the project's environment's dask command
START_SECONDS = 60


def started(*args: str, log: Path) -> subprocess.Popen:
    """A process of its own group (so that it and its children can be killed at once)."""
    with open(log, "w") as out:
        return subprocess.Popen([str(DASK), *args], stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)


def killed(processes: list[subprocess.Popen]) -> None:
    """Every process and its children gone: SIGTERM to each group, then SIGKILL."""
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for process in processes:
            try:
                os.killpg(process.pid, sig)
            except ProcessLookupError:
                pass
        for process in processes:
            try:
                process.wait(timeout=10)
            except subprocess.TimeoutExpired:
                pass


@pytest.fixture(scope="session")
def scheduler_file(tmp_path_factory):
    """A scheduler and two one-thread workers, separate processes on 127.0.0.1; the path of
    the scheduler's JSON file. All are killed, with their children, at the end."""
    folder = tmp_path_factory.mktemp("cluster")
    path = folder / "scheduler.json"
    processes = [started("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                         "--scheduler-file", str(path), log=folder / "scheduler.log")]
    try:
        for number in range(2):
            processes.append(started("worker", "--scheduler-file", str(path), "--nworkers", "1",
                                     "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1",
                                     "--local-directory", str(folder / f"w{number}"),
                                     log=folder / f"worker{number}.log"))
        with distributed.Client(scheduler_file=str(path), timeout=START_SECONDS) as client:
            client.wait_for_workers(2, timeout=START_SECONDS)
        yield path
    finally:
        killed(processes)


@pytest.fixture
def client(scheduler_file):
    with distributed.Client(scheduler_file=str(scheduler_file)) as client:
        yield client


def idle(client: "distributed.Client") -> None:
    """Wait until no worker runs a task (a cancelled task that was running finishes)."""
    deadline = time.monotonic() + START_SECONDS
    while any(client.processing().values()) and time.monotonic() < deadline:
        time.sleep(0.1)


def write_mesh(path: Path, vertices: np.ndarray, faces: np.ndarray) -> Path:
    meshset = pymeshlab.MeshSet()
    meshset.add_mesh(pymeshlab.Mesh(vertices, faces))
    meshset.save_current_mesh(str(path))
    return path


def records(report: Path) -> list[dict]:
    return [json.loads(line) for line in report.read_text().splitlines()]


@pytest.fixture
def inputs(tmp_path) -> list[Path]:
    """Real meshes (the bundled dragon, pymeshlab's samples), generated ones and a corrupt one
    (the last)."""
    folder = tmp_path / "in"
    folder.mkdir()
    found = [default_mesh_path(), SAMPLES / "cow.obj", SAMPLES / "bunny10k_textured.obj"]
    found += [write_mesh(folder / "cube.ply", *shapes.tiled_cube(6)),
              write_mesh(folder / "soup.off", *shapes.triangle_soup(300))]
    corrupt = folder / "corrupt.ply"
    corrupt.write_bytes(default_mesh_path().read_bytes()[:3000])
    return found + [corrupt]


def test_a_batch_on_the_cluster_writes_what_vbao_ao_writes_and_reports_a_corrupt_input(
        tmp_path, inputs, scheduler_file, client, capsys):
    out, reference = tmp_path / "out", tmp_path / "reference"
    code = cli.main(["batch", *map(str, inputs), "-o", str(out), *FAST, "--quiet",
                     "--scheduler", str(scheduler_file)])
    assert code == 2, "an input failed: the exit code says so"
    assert "corrupt.ply" in capsys.readouterr().err
    reference.mkdir()
    assert cli.main(["ao", *map(str, inputs[:-1]), "-o", str(reference), *FAST, "--quiet"]) == 0
    for source in inputs[:-1]:
        name = f"{source.stem}.ply"
        assert (out / name).read_bytes() == (reference / name).read_bytes(), name
    found = {Path(r["input"]).name: r for r in records(out / "vbao-batch.jsonl")}
    assert set(found) == {source.name for source in inputs}, "one record per input"
    workers = set(client.scheduler_info()["workers"])
    for source in inputs[:-1]:
        record = found[source.name]
        assert record["status"] == "ok" and record["error"] is None
        assert record["worker"] in workers and record["seconds"] > 0
        assert record["faces"] == len(read_arrays(source)[1])
        assert record["output"] == str(out / f"{source.stem}.ply")
    bad = found["corrupt.ply"]
    assert bad["status"] == "failed" and "corrupt.ply" in bad["error"] and bad["faces"] is None
    assert not (out / "corrupt.ply").exists()
    assert not list(out.glob(".vbao-*")), "no staging folder is left"


def waited_for_records(run: subprocess.Popen, report: Path, count: int) -> None:
    """Return once `report` holds `count` records or `run` has ended (AssertionError after
    START_SECONDS: a test never hangs)."""
    deadline = time.monotonic() + START_SECONDS
    while run.poll() is None and not (report.exists() and len(records(report)) >= count):
        assert time.monotonic() < deadline, f"no {count} records in {report} in time"
        time.sleep(0.02)


def test_an_interrupted_batch_leaves_no_partial_output_and_resume_finishes_only_the_rest(
        tmp_path, scheduler_file, client):
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir()
    copies = 10
    for number in range(copies):
        (folder / f"dragon{number:02}.ply").write_bytes(default_mesh_path().read_bytes())
    options = ["batch", str(folder), "-o", str(out), *FAST, "--quiet",
               "--scheduler", str(scheduler_file)]
    run = subprocess.Popen([sys.executable, "-m", "vbao_mesh", *options], start_new_session=True,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    report = out / "vbao-batch.jsonl"
    try:
        waited_for_records(run, report, 2)
        run.send_signal(signal.SIGINT)
        _, err = run.communicate(timeout=START_SECONDS)
    finally:
        killed([run])
    assert run.returncode != 0 and "Traceback" not in err, err
    idle(client)
    done = {path.name for path in out.glob("*.ply")}
    assert 2 <= len(done) < copies, f"the run stopped part way; its stderr: {err}"
    assert not list(out.glob(".vbao-*")), "no staging folder is left"

    assert cli.main(options + ["--resume"]) == 0
    second = records(report)[-copies:]
    # an output a running task landed after the interrupt gets its record from the output
    assert {Path(r["output"]).name for r in second if r["status"] == "skipped"
            or r.get("from_output")} == done
    recomputed = {Path(r["output"]).name for r in second if r["status"] == "ok"
                  and not r.get("from_output")}
    assert recomputed == {f"dragon{n:02}.ply" for n in range(copies)} - done
    reference = tmp_path / "reference.ply"
    assert cli.main(["ao", str(default_mesh_path()), str(reference), *FAST, "--quiet"]) == 0
    for number in range(copies):
        assert (out / f"dragon{number:02}.ply").read_bytes() == reference.read_bytes()


def six_dragons(tmp_path: Path) -> tuple[Path, Path]:
    """A folder `in` of six copies of the bundled dragon, and the output folder `out` to be."""
    folder = tmp_path / "in"
    folder.mkdir()
    for number in range(6):
        (folder / f"dragon{number}.ply").write_bytes(default_mesh_path().read_bytes())
    return folder, tmp_path / "out"


def six_dragons_batch(tmp_path: Path) -> tuple[subprocess.Popen, Path, Path]:
    """`vbao batch` of six dragons on one local worker, in a session of its own, its temporary
    files in a folder of tmp_path's: the run, its output folder and that temporary folder."""
    temporary = tmp_path / "tmp"
    temporary.mkdir()
    folder, out = six_dragons(tmp_path)
    run = subprocess.Popen([sys.executable, "-m", "vbao_mesh", "batch", str(folder), "-o",
                            str(out), "--viewpoints", "162", "--resolution", "320x240",
                            "--quiet", "--workers", "1"], start_new_session=True,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           env={**os.environ, "TMPDIR": str(temporary)})
    return run, out, temporary


def test_ctrl_c_stops_the_local_workers_at_once_and_removes_their_staging_folders(tmp_path):
    """... and their temporary files (private read folders, Dask's scratch space)."""
    run, out, temporary = six_dragons_batch(tmp_path)
    report = out / "vbao-batch.jsonl"
    try:
        waited_for_records(run, report, 1)
        os.killpg(run.pid, signal.SIGINT)  # a terminal's Ctrl-C goes to the whole group
        _, err = run.communicate(timeout=START_SECONDS)
    finally:
        killed([run])
    assert run.returncode != 0 and "Traceback" not in err, err
    time.sleep(1)  # a task that went on running would land its output now
    written = {Path(r["output"]).name for r in records(report) if r["status"] == "ok"}
    assert {path.name for path in out.glob("*.ply")} == written, "no output after the interrupt"
    assert len(written) < 6 and not list(out.glob(".vbao-*"))
    assert list(temporary.iterdir()) == [], "no temporary file is left"


def test_a_second_ctrl_c_while_the_batch_shuts_down_ends_it_as_one_does(tmp_path):
    """Ctrl-C, then Ctrl-C again 0.05 s after (the workers being stopped, the cluster
    closing, its folder being removed): one line, exit as interrupted, at once, no temporary
    file left and no process of the batch's alive. (Before: Dask's errors on stderr, 11 s.)"""
    run, out, temporary = six_dragons_batch(tmp_path)
    try:
        waited_for_records(run, out / "vbao-batch.jsonl", 1)
        os.killpg(run.pid, signal.SIGINT)
        time.sleep(0.05)
        with contextlib.suppress(ProcessLookupError):
            os.killpg(run.pid, signal.SIGINT)
        began = time.monotonic()
        _, err = run.communicate(timeout=START_SECONDS)
        ended = time.monotonic() - began
        alive = live_group_members(run.pid)
    finally:
        killed([run])
    # killed by the second SIGINT once all was done (Python's own handler is gone as it ends)
    # reads as 130 to a shell too
    assert run.returncode in (128 + signal.SIGINT, -signal.SIGINT), (run.returncode, err)
    assert err == "vbao: interrupted\n", err
    assert ended < 5, f"the shutdown took {ended:.1f} s after the second Ctrl-C"
    assert alive == [], "a process of the batch outlived it"
    assert list(temporary.iterdir()) == [], "no temporary file is left"


CHANNEL = ("a_v", "p_v", "p_o", "vmi", "pmi", "pmi_v", "seen", "ao_face")


@pytest.mark.parametrize("orthographic", [False, True])
def test_a_view_split_compute_equals_the_local_one_bit_for_bit(client, orthographic):
    vertices, faces = read_arrays(default_mesh_path())
    options = dict(viewpoints=42, resolution=(160, 120), orthographic=orthographic)
    split = vbao_mesh.compute(vertices, faces, **options, client=client)
    local = vbao_mesh.compute(vertices, faces, **options)
    for part in ("indptr", "indices", "data"):
        np.testing.assert_array_equal(getattr(split.counts(), part),
                                      getattr(local.counts(), part))
    for name in CHANNEL:
        assert getattr(split, name).tobytes() == getattr(local, name).tobytes(), name
    assert split.mi == local.mi and split.device == local.device


@pytest.mark.parametrize("keep_counts", [False, None])
def test_a_streamed_view_split_compute_equals_the_kept_local_one_bit_for_bit(
        client, keep_counts, monkeypatch):
    """162 views make several blocks of the channel's 32 views over several spans, streamed
    (False, or None past a budget of 0 bytes): the views go over the workers twice. The
    visibility's sums take the spans as they come."""
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", 0)
    vertices, faces = shapes.tiled_cube(8)
    options = dict(viewpoints=162, resolution=(64, 48), importance=np.linspace(1, 2, 162),
                   measure="visibility")
    split = vbao_mesh.compute(vertices, faces, **options, client=client, keep_counts=keep_counts)
    local = vbao_mesh.compute(vertices, faces, **options, keep_counts=True)
    assert split.pixel_counts is None
    for name in (*CHANNEL, "visibility"):
        assert getattr(split, name).tobytes() == getattr(local, name).tobytes(), name
    assert split.mi == local.mi


@pytest.mark.parametrize("keep_counts", [True, False])
def test_a_view_split_quality_run_is_the_level_it_reached_computed_locally_bit_for_bit(
        client, keep_counts):
    """Up the levels to 642 views (past a run of the channel's sums), each level's new views
    split over the workers; kept, and streamed (the second pass over the workers again)."""
    vertices, faces = shapes.torus(n=24)
    options = dict(viewpoints=642, resolution=(64, 48))
    split = vbao_mesh.compute(vertices, faces, **options, quality=1e-9, client=client,
                              keep_counts=keep_counts)
    local = vbao_mesh.compute(vertices, faces, **options, keep_counts=True)
    assert split.level == 3
    for name in CHANNEL:
        assert getattr(split, name).tobytes() == getattr(local, name).tobytes(), name
    assert split.mi == local.mi


def test_errors_in_dasks_event_loop_callbacks_are_not_logged_to_the_user(scheduler_file):
    """distributed's sync() schedules a cancel that fails with a NameError when Ctrl-C comes
    before its future exists; tornado logs that with a traceback on stderr. While vbao holds a
    cluster such logs stay quiet (the one line is the caller's)."""
    import logging
    from vbao_mesh.cluster.client import cluster_client
    with cluster_client(str(scheduler_file)):
        assert not logging.getLogger("tornado.application").isEnabledFor(logging.ERROR)


def test_vbao_ao_with_a_scheduler_writes_the_same_bytes(tmp_path, scheduler_file):
    source = str(default_mesh_path())
    assert cli.main(["ao", source, str(tmp_path / "local.ply"), *FAST, "--quiet"]) == 0
    assert cli.main(["ao", source, str(tmp_path / "split.ply"), *FAST, "--quiet",
                     "--scheduler", str(scheduler_file)]) == 0
    assert (tmp_path / "split.ply").read_bytes() == (tmp_path / "local.ply").read_bytes()


def test_inputs_are_files_folders_and_globs_once_each(tmp_path):
    for name in ("a.ply", "b.obj", "notes.txt", ".hidden.ply"):
        (tmp_path / name).write_text("x")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "c.off").write_text("x")
    found = expanded_inputs([str(tmp_path), str(tmp_path / "**" / "*.off"),
                             str(tmp_path / "a.ply")])
    assert [path.name for path in found] == ["a.ply", "b.obj", "c.off"]
    with pytest.raises(ValueError, match="no file matches"):
        expanded_inputs([str(tmp_path / "*.stl")])


def test_existing_outputs_or_report_stop_a_batch_before_it_starts(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "dragon.ply").write_text("mine")
    assert cli.main(["batch", str(default_mesh_path()), "-o", str(out), *FAST]) == 2
    assert "exists" in capsys.readouterr().err and (out / "dragon.ply").read_text() == "mine"
    (out / "dragon.ply").unlink()
    (out / "vbao-batch.jsonl").write_text("theirs")
    assert cli.main(["batch", str(default_mesh_path()), "-o", str(out), *FAST]) == 2
    assert "--resume" in capsys.readouterr().err
    assert (out / "vbao-batch.jsonl").read_text() == "theirs" and not (out / "dragon.ply").exists()


# --- the batch rules (docs/cluster.md): every check up front, before any cluster starts ---

def vbao(*args: str, env: dict | None = None, timeout: float = 60) -> subprocess.CompletedProcess:
    """`vbao ARGS` in a process of its own; a hang fails the test (TimeoutExpired)."""
    return subprocess.run([sys.executable, "-m", "vbao_mesh", *map(str, args)],
                          capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})


def exit_code(*argv: str) -> int:
    """cli.main's exit code, argparse's own refusals (SystemExit) included."""
    try:
        return cli.main([str(word) for word in argv])
    except SystemExit as stop:
        return stop.code


def one_error_line(run: subprocess.CompletedProcess) -> str:
    """The run's stderr, asserted to be one line beginning `vbao: error:` with exit 2."""
    assert run.returncode == 2, run.stderr
    lines = run.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("vbao: error: "), run.stderr
    return lines[0]


@pytest.mark.parametrize("command", ["ao", "batch"])
@pytest.mark.parametrize("extension", ["x/../../esc.ply", "../esc.ply", "/tmp/esc.ply", "",
                                       "ply/", "p\nly"])
def test_the_format_is_a_plain_extension_and_nothing_is_written_outside_the_folder(
        tmp_path, capsys, command, extension):
    out = tmp_path / "deep" / "out"
    code = exit_code(command, default_mesh_path(), "-o", out, "--format", extension, *FAST,
                     "--quiet")
    assert code == 2 and "--format" in capsys.readouterr().err
    assert [path.name for path in tmp_path.rglob("*")] == [], "nothing written anywhere"


@pytest.mark.parametrize("extension", ["stl", "xyz", "wrl", "dae", "e57"])
def test_a_batch_refuses_a_format_without_the_map_before_it_starts_like_vbao_ao(
        tmp_path, capsys, extension):
    out = tmp_path / "out"
    assert cli.main(["batch", str(default_mesh_path()), "-o", str(out), "--format", extension,
                     *FAST]) == 2
    assert "cannot hold the occlusion map" in capsys.readouterr().err and not out.exists()


@pytest.mark.parametrize("option", [["--importance", "nonsense"], ["--colour", "missing.png"],
                                    ["--distance", "0.5"], ["--importance", "best:0"]])
def test_a_batch_refuses_options_vbao_ao_refuses_before_any_cluster_starts(
        tmp_path, capsys, option, monkeypatch):
    def no_cluster(*args, **kwargs):
        raise AssertionError("a cluster was started for options refused up front")
    monkeypatch.setattr("vbao_mesh.cluster.client.cluster_client", no_cluster)
    out = tmp_path / "out"
    assert cli.main(["batch", str(default_mesh_path()), "-o", str(out), *option, *FAST]) == 2
    assert len(capsys.readouterr().err.splitlines()) == 1 and not out.exists()


@pytest.mark.parametrize("flag", ["--resume", "--force"])
def test_a_report_hard_linked_to_an_input_is_refused_and_the_input_untouched(tmp_path, capsys,
                                                                            flag):
    source = tmp_path / "dragon.ply"
    source.write_bytes(default_mesh_path().read_bytes())
    os.link(source, tmp_path / "report.jsonl")
    assert cli.main(["batch", str(source), "-o", str(tmp_path / "out"), "--report",
                     str(tmp_path / "report.jsonl"), flag, *FAST]) == 2
    assert "is an input" in capsys.readouterr().err
    assert source.read_bytes() == default_mesh_path().read_bytes()


def test_a_report_named_like_an_output_is_refused(tmp_path, capsys):
    out = tmp_path / "out"
    assert cli.main(["batch", str(default_mesh_path()), "-o", str(out), "--report",
                     str(out / "dragon.ply"), "--force", *FAST]) == 2
    assert "is an output" in capsys.readouterr().err and not out.exists()


def test_a_fifo_as_the_report_is_refused_up_front_without_waiting_for_a_reader(tmp_path):
    fifo = tmp_path / "report"
    os.mkfifo(fifo)
    run = vbao("batch", default_mesh_path(), "-o", tmp_path / "out", "--report", fifo,
               "--resume", *FAST, timeout=30)
    assert "not a regular file" in one_error_line(run)


def in_process_error(capsys, *argv: str) -> str:
    """The one line `vbao ARGV` says on stderr, run here, with exit 2 (for the cases whose
    bound a run in a process of its own has shown)."""
    assert exit_code(*argv) == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and err.startswith("vbao: error: "), err
    return err


def test_a_missing_scheduler_file_is_one_line_at_once_not_a_wait_for_it(tmp_path, capsys):
    missing = tmp_path / "missing.json"
    run = vbao("batch", default_mesh_path(), "-o", tmp_path / "out", *FAST, "--scheduler",
               missing, timeout=30)
    assert "missing.json" in one_error_line(run)
    assert "missing.json" in in_process_error(capsys, "ao", default_mesh_path(), "-o",
                                              tmp_path / "out", *FAST, "--scheduler", missing)


@pytest.mark.parametrize("command", ["ao", "batch"])
@pytest.mark.parametrize("text", ['{"address": 12', '{"no address": "here"}', "[]"])
def test_a_garbage_scheduler_file_is_one_line(tmp_path, capsys, command, text):
    garbage = tmp_path / "garbage.json"
    garbage.write_text(text)
    assert cli.main([command, str(default_mesh_path()), "-o", str(tmp_path / "out"), *FAST,
                     "--scheduler", str(garbage)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vbao: error: ") and "not a Dask scheduler file" in err
    assert len(err.splitlines()) == 1


@pytest.fixture
def silent_listener():
    """A TCP address that accepts connections and never says a word."""
    import socket
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen()
    yield f"tcp://127.0.0.1:{server.getsockname()[1]}"
    server.close()


def test_a_scheduler_that_never_answers_is_one_line_within_the_timeout(
        tmp_path, silent_listener, capsys, monkeypatch):
    start = time.monotonic()
    run = vbao("batch", default_mesh_path(), "-o", tmp_path / "out", *FAST, "--scheduler",
               silent_listener, env={"VBAO_SCHEDULER_TIMEOUT": "1"}, timeout=30)
    assert silent_listener in one_error_line(run) and "did not answer" in run.stderr
    assert time.monotonic() - start < 20, "the bound of 1 s applies to the whole contact"
    assert not (tmp_path / "out").exists(), "no empty report, nor the folder made for it"
    monkeypatch.setenv("VBAO_SCHEDULER_TIMEOUT", "1")
    assert "did not answer in 1 s" in in_process_error(
        capsys, "ao", default_mesh_path(), tmp_path / "ao.ply", *FAST, "--scheduler",
        silent_listener)


def test_a_scheduler_lost_while_dask_reconnects_is_no_answer_not_an_internal_error():
    """Dask's connection pool can raise RuntimeError ("Cannot change state of expiring
    Timeout", asyncio's timeout scope rescheduled twice) from a scheduler call when the
    scheduler dies during a reconnect: that is a scheduler that did not answer."""
    from vbao_mesh.cluster.client import workers

    class Gone:
        class scheduler:
            address = "tcp://127.0.0.1:9"

            @staticmethod
            def identity(n_workers):
                return None

        @staticmethod
        def sync(*args, **kwargs):
            raise RuntimeError("Cannot change state of expiring Timeout")

    with pytest.raises(ValueError, match="tcp://127.0.0.1:9 did not answer in 3 s"):
        workers(Gone, 3.0)


def held_report(tmp_path: Path) -> tuple[Path, list[str]]:
    """A folder where the dragon's output exists (written by `vbao ao`), and the batch
    options that resume on it, skipping that output: no cluster is needed."""
    out = tmp_path / "out"
    out.mkdir()
    assert cli.main(["ao", str(default_mesh_path()), str(out / "dragon.ply"), *FAST,
                     "--quiet"]) == 0
    return out / "vbao-batch.jsonl", ["batch", str(default_mesh_path()), "-o", str(out), *FAST,
                                      "--quiet", "--resume"]


def test_a_second_batch_on_a_locked_report_is_refused(tmp_path, capsys):
    import fcntl
    report, options = held_report(tmp_path)
    report.write_text("")
    with open(report) as holder:
        fcntl.flock(holder, fcntl.LOCK_EX)
        assert cli.main(options) == 2
    assert "in use by another batch" in capsys.readouterr().err and report.read_text() == ""


def test_resume_starts_its_records_on_a_fresh_line_after_a_cut_one(tmp_path):
    report, options = held_report(tmp_path)
    cut = '{"input": "x", "output": "y", "status": "ok", "err'
    report.write_text(cut)
    assert cli.main(options) == 0
    lines = report.read_text().splitlines()
    assert lines[0] == cut and [json.loads(line)["input"] for line in lines[1:]] == [
        str(default_mesh_path())]


def test_resume_records_an_output_that_landed_without_a_record_from_the_output_itself(
        tmp_path):
    report, options = held_report(tmp_path)
    assert cli.main(options) == 0
    (record,) = records(report)
    assert record["status"] == "ok" and record["faces"] == len(read_arrays(
        default_mesh_path())[1]) and record["from_output"] is True
    assert cli.main(options) == 0
    assert [r["status"] for r in records(report)] == ["ok", "skipped"], "recorded once"


@pytest.fixture(scope="module")
def lonely_scheduler(tmp_path_factory):
    """The JSON file of a scheduler that no worker ever joins."""
    folder = tmp_path_factory.mktemp("lonely")
    path = folder / "scheduler.json"
    process = started("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                      "--scheduler-file", str(path), log=folder / "scheduler.log")
    try:
        deadline = time.monotonic() + START_SECONDS
        while not path.exists():
            assert time.monotonic() < deadline, "the scheduler did not start"
            time.sleep(0.1)
        yield path
    finally:
        killed([process])


def test_a_scheduler_without_workers_is_one_line_within_the_timeout(tmp_path, lonely_scheduler,
                                                                    capsys, monkeypatch):
    run = vbao("batch", default_mesh_path(), "-o", tmp_path / "out", *FAST, "--scheduler",
               lonely_scheduler, env={"VBAO_SCHEDULER_TIMEOUT": "1"}, timeout=40)
    assert "has no workers (none joined in 1 s)" in one_error_line(run)
    monkeypatch.setenv("VBAO_SCHEDULER_TIMEOUT", "1")
    start = time.monotonic()   # timed in this process: no interpreter start-up in the figure
    assert "has no workers (none joined in 1 s)" in in_process_error(
        capsys, "ao", default_mesh_path(), tmp_path / "ao.ply", *FAST, "--scheduler",
        lonely_scheduler)
    assert time.monotonic() - start < 8, "the bound of 1 s, not the default 10 s, applies"


@pytest.mark.parametrize("number", [signal.SIGTERM, signal.SIGHUP])
def test_sigterm_and_sighup_interrupt_like_ctrl_c(tmp_path, number):
    import socket
    with socket.socket() as server:
        server.bind(("127.0.0.1", 0))
        server.listen()
        server.settimeout(START_SECONDS)
        run = subprocess.Popen(
            [sys.executable, "-m", "vbao_mesh", "batch", str(default_mesh_path()), "-o",
             str(tmp_path / "out"), *FAST, "--scheduler",
             f"tcp://127.0.0.1:{server.getsockname()[1]}"], stderr=subprocess.PIPE, text=True,
            env={**os.environ, "VBAO_SCHEDULER_TIMEOUT": "60"}, start_new_session=True)
        try:
            connection, _ = server.accept()  # the batch waits for the scheduler's word
            run.send_signal(number)
            _, err = run.communicate(timeout=START_SECONDS)
            connection.close()
        finally:
            killed([run])
    assert run.returncode == 128 + number and err == "vbao: interrupted\n", err
    assert not (tmp_path / "out").exists(), "no empty report, nor the folder made for it"


def test_an_interrupt_ends_the_handshake_at_once_even_where_a_cancellation_is_lost(monkeypatch):
    """Ctrl-C (SIGTERM, SIGHUP) while the scheduler's handshake waits ends it at once, not
    at the end of $VBAO_SCHEDULER_TIMEOUT, even where the handshake goes on waiting after its
    first cancellation, as one that lands just as an awaited step completes can be lost
    (Python 3.11's asyncio.wait_for then returns the step's result): the SIGHUP test once
    took the whole 60 s of its timeout to end."""
    import asyncio

    from vbao_mesh.cluster import client

    async def deaf(address, timeout):   # a connect that takes one cancellation for nothing
        try:
            await asyncio.sleep(timeout)
        except asyncio.CancelledError:
            pass
        await asyncio.sleep(timeout)

    monkeypatch.setattr(client, "connect", deaf)
    main = threading.main_thread().ident   # where a Ctrl-C lands, waking the loop's select
    threading.Timer(0.3, signal.pthread_kill, [main, signal.SIGINT]).start()
    start = time.monotonic()
    with pytest.raises(KeyboardInterrupt):
        client.answered("tcp://127.0.0.1:9", 30)
    assert time.monotonic() - start < 5, "the handshake held the interrupt"


def test_a_name_holding_a_line_break_cannot_add_a_line_to_an_error(tmp_path, capsys):
    bad = tmp_path / "evil\nvbao: error: forged.ply"
    bad.write_bytes(b"ply\nnonsense")
    for command in (["ao", str(bad), str(tmp_path / "out.ply")],
                    ["batch", str(tmp_path / "missing\n*.ply"), "-o", str(tmp_path / "out")],
                    ["ao", str(tmp_path / "missing\n.ply"), str(tmp_path / "out.ply")]):
        assert exit_code(*command, *FAST) == 2
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and "\\n" in err, err


def test_a_name_that_is_no_utf8_is_read_and_its_output_refused_in_one_line(tmp_path, capsys):
    source = tmp_path / os.fsdecode(b"dr\xffgon.ply")
    source.write_bytes(default_mesh_path().read_bytes())
    assert exit_code("ao", source, tmp_path / "out.ply", *FAST, "--quiet") == 0
    assert exit_code("ao", source, "-o", tmp_path / "out", *FAST, "--quiet") == 2
    err = capsys.readouterr().err
    assert len(err.splitlines()) == 1 and "not UTF-8" in err and "\\udcff" in err, err


def test_a_symlink_loop_or_a_name_past_path_max_is_one_line(tmp_path, capsys):
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    long = tmp_path / (("x" * 200 + "/") * 25) / "out.ply"
    for command in (["ao", default_mesh_path(), loop / "out.ply"], ["ao", loop, "out.ply"],
                    ["ao", default_mesh_path(), long],
                    ["batch", default_mesh_path(), "-o", loop],
                    ["batch", loop / "*.ply", "-o", tmp_path / "out"]):
        assert exit_code(*command, *FAST, "--quiet") == 2
        err = capsys.readouterr().err
        assert len(err.splitlines()) == 1 and err.startswith("vbao: error: "), err


def test_globs_take_each_real_file_once_through_a_link_to_a_parent(tmp_path):
    (tmp_path / "in" / "sub").mkdir(parents=True)
    (tmp_path / "in" / "a.ply").write_text("x")
    (tmp_path / "in" / "sub" / "up").symlink_to(tmp_path / "in")
    (tmp_path / "in" / "b.ply").symlink_to(tmp_path / "in" / "a.ply")
    found = expanded_inputs([str(tmp_path / "in" / "**" / "*.ply")])
    assert [path.name for path in found] == ["a.ply"]


def test_globs_and_folders_never_take_the_batchs_own_outputs_or_report(tmp_path):
    (tmp_path / "in" / "out").mkdir(parents=True)
    for name in ("a.ply", "out/a.ply", "report.ply"):
        (tmp_path / "in" / name).write_text("x")
    leave_out = (tmp_path / "in" / "out", tmp_path / "in" / "report.ply")
    for pattern in (tmp_path / "in" / "**" / "*.ply", tmp_path / "in"):
        found = expanded_inputs([str(pattern)], leave_out=leave_out)
        assert found == [tmp_path / "in" / "a.ply"], found


def test_workers_are_at_most_the_cores(tmp_path, capsys):
    assert cli.main(["batch", str(default_mesh_path()), "-o", str(tmp_path / "out"),
                     "--workers", str((os.cpu_count() or 1) + 1)]) == 2
    assert "cores" in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_option_files_go_to_the_workers_absolute(tmp_path, monkeypatch):
    from vbao_mesh.cli.batch import absolute_paths
    monkeypatch.chdir(tmp_path)
    Path("weights.txt").write_text("1\n" * 42)
    Path("light.png").write_text("x")
    options = absolute_paths({"importance": "weights.txt", "colour": "light.png", "clip": 1})
    assert options == {"importance": str(tmp_path / "weights.txt"),
                       "colour": str(tmp_path / "light.png"), "clip": 1}
    assert absolute_paths({"importance": "best:3", "colour": None}) == {
        "importance": "best:3", "colour": None}


def test_a_report_that_cannot_be_written_is_said_once_and_the_batch_goes_on(
        tmp_path, scheduler_file):
    import resource

    def no_file_may_grow() -> None:   # the coordinator's disk is full; the workers' is not
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (0, 0))
    sources = [write_mesh(tmp_path / f"cube{n}.ply", *shapes.tiled_cube(4)) for n in range(2)]
    out = tmp_path / "out"
    options = ["batch", *map(str, sources), "-o", str(out), *FAST, "--quiet", "--scheduler",
               str(scheduler_file)]
    run = subprocess.run([sys.executable, "-m", "vbao_mesh", *options], capture_output=True,
                         text=True, timeout=120, preexec_fn=no_file_may_grow)
    assert "cannot write the report (File too large)" in one_error_line(run)
    assert "vbao-batch.jsonl" in run.stderr
    assert sorted(path.name for path in out.glob("*.ply")) == ["cube0.ply", "cube1.ply"]
    assert cli.main(options + ["--resume"]) == 0
    assert [(r["status"], r["from_output"]) for r in records(out / "vbao-batch.jsonl")] == [
        ("ok", True), ("ok", True)]


def test_a_scheduler_killed_mid_batch_ends_it_in_lines_that_say_so(tmp_path):
    """Its own scheduler and worker, the scheduler killed after the first record."""
    path = tmp_path / "scheduler.json"
    scheduler = started("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                        "--scheduler-file", str(path), log=tmp_path / "scheduler.log")
    processes = [scheduler, started("worker", "--scheduler-file", str(path), "--nworkers", "1",
                                    "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1",
                                    log=tmp_path / "worker.log")]
    try:
        with distributed.Client(scheduler_file=str(path), timeout=START_SECONDS) as client:
            client.wait_for_workers(1, timeout=START_SECONDS)
        folder, out = six_dragons(tmp_path)
        run = subprocess.Popen([sys.executable, "-m", "vbao_mesh", "batch", str(folder), "-o",
                                str(out), "--viewpoints", "162", "--resolution", "320x240",
                                "--quiet", "--scheduler", str(path)], stderr=subprocess.PIPE,
                               text=True, env={**os.environ, "VBAO_SCHEDULER_TIMEOUT": "3"})
        report = out / "vbao-batch.jsonl"
        waited_for_records(run, report, 1)
        os.killpg(scheduler.pid, signal.SIGKILL)
        _, err = run.communicate(timeout=START_SECONDS)
    finally:
        for process in processes:   # a worker whose scheduler is gone is slow to stop
            with contextlib.suppress(ProcessLookupError):
                os.killpg(process.pid, signal.SIGKILL)
            process.wait()
    last = err.splitlines()[-1]   # lost, or (a slower loss) asked and not answered
    assert run.returncode == 2 and ("lost the Dask scheduler" in last
                                    or "did not answer in 3 s" in last), err
    assert all(line.startswith("vbao: error: ") for line in err.splitlines()), err
    found = records(report)
    assert len(found) > 1 and "NoneType" not in report.read_text(), report.read_text()
    assert all(r["error"] is None or "was lost" in r["error"] for r in found), report.read_text()


def converted_here(argv: list[str], work, pairs: list[tuple[Path, Path]], report: Path,
                   found: list[dict]) -> None:
    """The batch's convert_pending of `pairs`, run in this process with the options of `vbao
    batch ARGV` and work(options, input, output) on the workers (a function of the test's
    own, sent by value), its records appended to `found` and to `report`."""
    from vbao_mesh.cli import batch
    from vbao_mesh.cli.batch_report import opened_report
    from vbao_mesh.cli.main import build_parser
    from vbao_mesh.cli.options import filter_options
    args = build_parser().parse_args(["batch", *argv])
    with opened_report(report, args, []) as opened:
        batch.convert_pending(args, functools.partial(work, filter_options(args)), pairs,
                              opened, found)


def test_a_retry_that_finds_the_output_its_own_task_landed_records_it_ok(tmp_path,
                                                                         scheduler_file):
    from vbao_mesh.cli import batch

    def landed_then_died(marker: str, options: dict, source: str, target: str) -> dict:
        """On a worker (sent by value: a local function): the first time, write the output
        and kill this worker before it can say so, and Dask retries the task; afterwards,
        the batch's own task."""
        if not os.path.exists(marker):
            Path(marker).touch()
            batch.convert_task(options, False, source, target)
            os._exit(1)
        return batch.convert_task(options, False, source, target)
    out = tmp_path / "out"
    out.mkdir()
    found: list[dict] = []
    converted_here([str(default_mesh_path()), "-o", str(out), *FAST, "--quiet", "--scheduler",
                    str(scheduler_file)],
                   functools.partial(landed_then_died, str(tmp_path / "marker")),
                   [(default_mesh_path(), out / "dragon.ply")], out / "report.jsonl", found)
    assert (tmp_path / "marker").exists(), "the first try landed the output and died"
    (record,) = found
    assert record["status"] == "ok" and record["from_output"] and record["faces"] == 10000
    assert records(out / "report.jsonl") == found


@contextlib.contextmanager
def one_worker(scheduler_file: Path, log: Path):
    """A worker with its nanny, one thread, joined to the scheduler of `scheduler_file`
    (`lonely_scheduler`: then its only one); its process, the group leader, is given, and
    killed with its group at the end."""
    worker = started("worker", "--scheduler-file", str(scheduler_file), "--nworkers", "1",
                     "--nthreads", "1", "--no-dashboard", "--host", "127.0.0.1", log=log)
    try:
        with distributed.Client(scheduler_file=str(scheduler_file),
                                timeout=START_SECONDS) as client:
            client.wait_for_workers(1, timeout=START_SECONDS)
        yield worker
    finally:
        killed([worker])


def killed_when_busy(scheduler_file: Path, log: Path, *argv: str, seconds: int = 2
                     ) -> tuple[subprocess.Popen, str, float]:
    """Run `vbao ARGV` (VBAO_SCHEDULER_TIMEOUT=`seconds`) on the scheduler of `scheduler_file`
    with `one_worker` of its own; kill that worker with its nanny (SIGKILL to its group: none
    comes back) once it runs a task; the ended run, its stderr and the seconds it took to end
    after the kill (a run that hangs fails the test)."""
    run = None
    try:
        with one_worker(scheduler_file, log) as worker, distributed.Client(
                scheduler_file=str(scheduler_file), timeout=START_SECONDS) as client:
            run = subprocess.Popen([sys.executable, "-m", "vbao_mesh", *argv, "--scheduler",
                                    str(scheduler_file)], stderr=subprocess.PIPE, text=True,
                                   env={**os.environ, "VBAO_SCHEDULER_TIMEOUT": str(seconds)})
            deadline = time.monotonic() + START_SECONDS
            while not any(client.processing().values()):
                assert run.poll() is None and time.monotonic() < deadline, "no task started"
                time.sleep(0.05)
            os.killpg(worker.pid, signal.SIGKILL)
            kill = time.monotonic()
            _, err = run.communicate(timeout=START_SECONDS)
    finally:
        killed([run] if run else [])
    return run, err, time.monotonic() - kill


def test_vbao_ao_whose_only_worker_dies_mid_compute_is_one_line_within_the_timeout(
        tmp_path, lonely_scheduler):
    run, err, _ = killed_when_busy(lonely_scheduler, tmp_path / "worker.log", "ao",
                                   str(default_mesh_path()), str(tmp_path / "out.ply"),
                                   "--viewpoints", "2562", "--resolution", "640x480", "--quiet")
    assert run.returncode == 2 and err.startswith("vbao: error: "), err
    assert len(err.splitlines()) == 1, err
    assert "has had no worker for 2 s" in err or "lost the views" in err, err
    assert not (tmp_path / "out.ply").exists()


def test_a_batch_whose_only_worker_dies_with_its_nanny_ends_in_time_with_a_record_per_task(
        tmp_path, lonely_scheduler):
    """The worker and its nanny killed while a task runs: the batch ends within the bound
    (VBAO_SCHEDULER_TIMEOUT=2), exit 2, its last line naming the scheduler that has no
    worker, every task it had submitted recorded "failed" with the reason (never "NoneType:
    None"), the inputs never submitted counted in that line, and no staging folder of a dead
    worker of this host left (one is planted: this worker was killed before it wrote)."""
    from vbao_mesh.meshlab.output import STAGING_PREFIX, staging_host
    folder, out = six_dragons(tmp_path)
    dead = subprocess.Popen(["true"])
    dead.wait()
    out.mkdir()
    (out / f"{STAGING_PREFIX}{staging_host()}-{dead.pid}-planted").mkdir()
    run, err, took = killed_when_busy(lonely_scheduler, tmp_path / "worker.log", "batch",
                                      str(folder), "-o", str(out), "--viewpoints", "162",
                                      "--resolution", "320x240", "--quiet")
    assert took < 15, f"the batch took {took:.1f} s to end after its bound of 2 s"
    lines = err.splitlines()
    assert run.returncode == 2 and all(line.startswith("vbao: error: ") for line in lines), err
    assert "the Dask scheduler tcp://127.0.0.1:" in lines[-1], err
    assert "has had no worker for 2 s" in lines[-1], err
    assert (out / "vbao-batch.jsonl").exists(), err
    found = records(out / "vbao-batch.jsonl")
    assert found and all(r["status"] == "failed" and r["error"].startswith(
        "the task was lost: the Dask scheduler") and "no worker for 2 s" in r["error"]
        for r in found), found
    assert f"{6 - len(found)} inputs not started" in lines[-1], err
    assert len(lines) == len(found) + 1, "one line per failed record, then the reason"
    assert not list(out.glob("*.ply")) and not list(out.glob(".vbao-*")), list(out.iterdir())


def test_a_force_batch_records_ok_an_output_its_task_replaced_and_failed_one_it_never_did(
        tmp_path, lonely_scheduler, monkeypatch):
    """--force over two outputs that exist (other files): the dragon's task places its
    output, then kills its worker with its nanny (the only worker: no retry); the cube's
    fails without placing anything (if it runs first; else it is lost with the worker). The
    dragon's output, another inode than at the start, is its lost task's own ("ok", from the
    output); the cube's, the same file as at the start, is not ("failed", untouched)."""
    from vbao_mesh.cli import batch

    def placed_then_gone(options: dict, source: str, target: str) -> dict:
        """On the worker (sent by value: a local function): the dragon's output placed, then
        the worker and its nanny killed before either can say so; the cube's a failure. A
        dragon that failed, placing nothing, is returned as it is: its record says why."""
        if Path(source).stem != "dragon":
            raise ValueError("the cube's planted failure")
        record = batch.convert_task(options, True, source, target)
        if record["status"] != "ok":
            return record
        os.killpg(os.getpgid(0), signal.SIGKILL)
    out = tmp_path / "out"
    out.mkdir()
    cube = write_mesh(tmp_path / "cube.ply", *shapes.tiled_cube(4))
    for name in ("dragon.ply", "cube.ply"):
        (out / name).write_bytes(cube.read_bytes())   # what --force replaces
    monkeypatch.setenv("VBAO_SCHEDULER_TIMEOUT", "2")
    found: list[dict] = []
    with one_worker(lonely_scheduler, tmp_path / "worker.log"), \
            pytest.raises(ValueError, match="has had no worker for 2 s"):
        converted_here([str(default_mesh_path()), str(cube), "-o", str(out), *FAST, "--quiet",
                        "--force", "--scheduler", str(lonely_scheduler)], placed_then_gone,
                       [(default_mesh_path(), out / "dragon.ply"), (cube, out / "cube.ply")],
                       out / "report.jsonl", found)
    dragon, cube_record = (next(r for r in found if r["input"] == str(path))
                           for path in (default_mesh_path(), cube))
    assert dragon["status"] == "ok" and dragon["from_output"] and dragon["faces"] == 10000
    assert (out / "dragon.ply").read_bytes() != cube.read_bytes(), "the dragon's was placed"
    assert cube_record["status"] == "failed" and ("the task was lost" in cube_record["error"]
                                                  or "planted" in cube_record["error"]), found
    assert (out / "cube.ply").read_bytes() == cube.read_bytes(), "the cube's is untouched"
    assert records(out / "report.jsonl") == found


def test_an_interrupt_before_the_start_thread_runs_is_raised_at_once_and_starts_nothing(
        tmp_path, monkeypatch):
    """An interrupt in the instant the local cluster's start thread is being started, before
    it runs (Thread.start interrupted here): raised at once, not waited on for the start to
    give up, and the thread, when it runs after all, starts no cluster."""
    from vbao_mesh.cluster import client
    interrupted: list[threading.Thread] = []

    def interrupted_start(thread: threading.Thread) -> None:
        interrupted.append(thread)
        raise KeyboardInterrupt
    clusters: list[dict] = []
    monkeypatch.setattr(client, "LocalCluster", lambda **options: clusters.append(options))
    with monkeypatch.context() as patch:
        patch.setattr(threading.Thread, "start", interrupted_start)
        start = time.monotonic()
        with pytest.raises(KeyboardInterrupt):
            client.started_cluster(1, str(tmp_path), contextlib.ExitStack())
        took = time.monotonic() - start
    assert took < 1, f"the interrupt was raised after {took:.1f} s"
    (late,) = interrupted
    late.start()
    late.join()
    assert clusters == [], "the thread that ran after all started a cluster"


@pytest.mark.parametrize("number", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_the_instant_the_private_folder_is_made_removes_it_and_starts_nothing(
        tmp_path, monkeypatch, number):
    """Ctrl-C, or SIGTERM (made KeyboardInterrupt as `vbao` makes it), delivered the instant
    the run's private temporary folder exists (as its os.mkdir returns, before the folder's
    removal is registered): the interrupt is raised, with the signal's name, the folder is
    gone, and no cluster was started."""
    from vbao_mesh.cluster import client
    from vbao_mesh.signals import terminations_as_interrupts
    made: list[str] = []
    real_mkdir = os.mkdir

    def mkdir_then_signal(path, *args, **kwargs) -> None:
        real_mkdir(path, *args, **kwargs)
        if Path(path).name.startswith("vbao-batch-"):
            made.append(str(path))
            signal.raise_signal(number)
    clusters: list[dict] = []
    monkeypatch.setattr(client, "LocalCluster", lambda **options: clusters.append(options))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    with terminations_as_interrupts(), pytest.raises(KeyboardInterrupt) as raised:
        with monkeypatch.context() as patch:
            patch.setattr(os, "mkdir", mkdir_then_signal)
            with client.cluster_client(workers=1):
                pass
    assert len(made) == 1, f"the private folder was made {len(made)} times"
    assert list(tmp_path.iterdir()) == [], "the private folder is left behind"
    assert str(raised.value) == ("" if number == signal.SIGINT else "SIGTERM"), raised.value
    assert clusters == [], "a cluster was started after the interrupt"


class StandInCluster:
    """A local cluster's stand-in, its close a wait (moments an interrupt can land in) and its
    workers a nanny that records being stopped at once."""
    made: list = []

    def __init__(self, **options) -> None:
        self.closed = self.stopped = False
        self.workers = {"worker": types.SimpleNamespace(pid=None,
                                                        close_gracefully=self.stop)}
        self.made.append(self)

    def stop(self) -> None:
        self.stopped = True

    def close(self) -> None:
        for _ in range(3):
            time.monotonic()
        self.closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exception) -> None:
        self.close()


@pytest.fixture
def stand_ins(tmp_path, monkeypatch):
    """cluster.client with stand-ins for Dask's LocalCluster and Client, the temporary folder
    in tmp_path: (the module, the clusters it made)."""
    from vbao_mesh.cluster import client
    monkeypatch.setattr(StandInCluster, "made", [])
    monkeypatch.setattr(client, "LocalCluster", StandInCluster)
    monkeypatch.setattr(client, "Client", lambda cluster: contextlib.nullcontext(cluster))
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    return client, StandInCluster.made


def ctrl_c_at(moment: int, traced: set[str], body: Callable[[types.SimpleNamespace], None]
              ) -> tuple[bool, str]:
    """Run body(phase) with Ctrl-C raised at its `moment`-th moment (a function's start, a
    builtin call's return: where the interpreter runs signal handlers) in the files `traced`
    while it sets `phase.on`: whether KeyboardInterrupt came out of it, and where it landed."""
    phase, moments, where = types.SimpleNamespace(on=False), 0, ""

    def event(frame, kind, arg) -> None:
        nonlocal moments, where
        if kind in ("call", "c_return") and phase.on and frame.f_code.co_filename in traced:
            moments += 1
            if moments == moment:
                where = f"{kind} in {Path(frame.f_code.co_filename).name}:{frame.f_lineno}"
                signal.raise_signal(signal.SIGINT)
    sys.setprofile(event)
    try:
        body(phase)
    except KeyboardInterrupt:
        return True, where
    finally:
        sys.setprofile(None)
    return False, where


def test_ctrl_c_at_any_moment_of_the_local_clusters_setup_leaves_nothing_open(
        tmp_path, stand_ins):
    """Ctrl-C at each moment in turn where Python lets it land in a local cluster's set-up,
    in cluster.client's, tempfile's and contextlib's code, from the private folder's making
    until the client is given (the cluster and client are stand-ins): the interrupt is raised,
    the private folder is gone, and every cluster started is closed. The last try runs the
    whole set-up uninterrupted."""
    client, clusters = stand_ins

    def set_up(phase) -> None:
        phase.on = True
        with client.cluster_client(workers=1):
            phase.on = False
    for moment in itertools.count(1):
        interrupted, where = ctrl_c_at(
            moment, {client.__file__, tempfile.__file__, contextlib.__file__}, set_up)
        assert list(tmp_path.iterdir()) == [], f"Ctrl-C at {where}: the folder is left"
        assert all(cluster.closed for cluster in clusters), \
            f"Ctrl-C at {where}: a cluster is left open"
        if not interrupted:
            break
    assert moment > 50 and len(clusters) > 1, (moment, len(clusters))


def live_group_members(group: int) -> list[int]:
    """The pids of the processes of process group `group` that are not zombies."""
    found = []
    for entry in os.listdir("/proc"):
        try:
            with open(f"/proc/{entry}/stat") as stat:
                fields = stat.read().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            continue
        if entry.isdigit() and int(fields[2]) == group and fields[0] != "Z":
            found.append(int(entry))
    return found


def spawning_worker(group: int) -> bool:
    """Whether a process of `group` is a worker that multiprocessing is spawning."""
    for pid in live_group_members(group):
        with contextlib.suppress(OSError), open(f"/proc/{pid}/cmdline", "rb") as cmdline:
            if b"spawn_main" in cmdline.read():
                return True
    return False


@pytest.mark.parametrize("number, moment", [
    (signal.SIGINT, "spawn"), (signal.SIGTERM, "spawn"), (signal.SIGHUP, "spawn"),
    (signal.SIGINT, "folder"), (signal.SIGTERM, "folder")])
def test_an_interrupt_while_the_local_cluster_starts_ends_the_batch_at_once_leaving_nothing(
        tmp_path, number, moment):
    """Ctrl-C (to the whole group, as a terminal sends it), SIGTERM or SIGHUP (to vbao alone)
    as soon as the first local worker process is being spawned, or as soon as the run's
    private temporary folder appears (the cluster's start about to begin): exit 128 + the
    signal within a few seconds, the one line `vbao: interrupted`, no process of the run
    left, nothing left in TMPDIR, and no report nor output folder (no record was written)."""
    temporary, out = tmp_path / "tmp", tmp_path / "out"
    temporary.mkdir()
    run = subprocess.Popen([sys.executable, "-m", "vbao_mesh", "batch", str(default_mesh_path()),
                            "-o", str(out), *FAST, "--quiet", "--workers", "1"],
                           start_new_session=True, stderr=subprocess.PIPE, text=True,
                           env={**os.environ, "TMPDIR": str(temporary)})
    try:
        deadline = time.monotonic() + START_SECONDS
        while not (spawning_worker(run.pid) if moment == "spawn" else any(
                temporary.glob("vbao-batch-*"))):
            assert run.poll() is None and time.monotonic() < deadline, f"no {moment} seen"
            time.sleep(0.01 if moment == "spawn" else 0.001)
        if number == signal.SIGINT:
            os.killpg(run.pid, number)
        else:
            run.send_signal(number)
        sent = time.monotonic()
        _, err = run.communicate(timeout=START_SECONDS)
        took = time.monotonic() - sent
        deadline = time.monotonic() + 10   # a killed worker's parent reaps it
        while live_group_members(run.pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = live_group_members(run.pid)
    finally:
        killed([run])
    assert run.returncode == 128 + number and err == "vbao: interrupted\n", (run.returncode, err)
    assert took < 10, f"the interrupt took {took:.1f} s to end the batch"
    assert left == [], "no process of the run is left"
    assert list(temporary.iterdir()) == [], "no temporary file is left"
    assert not out.exists(), "no report, nor the folder made for it"


def test_ctrl_c_at_any_moment_of_the_local_clusters_teardown_leaves_nothing_open(
        tmp_path, stand_ins):
    """A second Ctrl-C, at each moment in turn where Python lets it land, while a batch's
    local cluster shuts down after its work (the client closing, the cluster closing, the
    private folder, holding the workers' files, being removed): the interrupt is raised, the
    private folder is gone, and every cluster is closed or its workers stopped at once. The
    cluster and client are stand-ins; the cluster's close is traced as a slow one would be."""
    import shutil
    client, clusters = stand_ins

    def work_then_tear_down(phase) -> None:
        with client.cluster_client(workers=1):
            private, = tmp_path.iterdir()
            (private / "worker-1").mkdir()   # the workers' files, as Dask leaves them
            (private / "worker-1" / "storage").write_bytes(b"spilled")
            (private / "read-1.ply").write_bytes(b"ply")
            phase.on = True
    traced = {client.__file__, tempfile.__file__, contextlib.__file__, shutil.__file__,
              __file__}
    for moment in itertools.count(1):
        interrupted, where = ctrl_c_at(moment, traced, work_then_tear_down)
        assert list(tmp_path.iterdir()) == [], f"Ctrl-C at {where}: the folder is left"
        assert all(cluster.closed or cluster.stopped for cluster in clusters), \
            f"Ctrl-C at {where}: a cluster is left open, its workers running"
        if not interrupted:
            break
    assert moment > 20, moment
