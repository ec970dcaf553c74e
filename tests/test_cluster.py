"""Dask: `vbao batch` on a real scheduler and two real worker processes writes, byte for byte,
what `vbao ao` writes; a bad input is reported, not fatal; an interrupted run leaves no partial
output and `--resume` finishes only what is missing; a view-split `compute` equals the local
one bit for bit."""
import json
import os
import signal
import subprocess
import sys
import time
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
        (folder / f"dragon{number:02}.ply").symlink_to(default_mesh_path())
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
    assert 2 <= len(done) < copies, "the run stopped part way"
    assert not list(out.glob(".vbao-*")), "no staging folder is left"

    assert cli.main(options + ["--resume"]) == 0
    second = records(report)[-copies:]
    assert {Path(r["output"]).name for r in second if r["status"] == "skipped"} == done
    recomputed = {Path(r["output"]).name for r in second if r["status"] == "ok"}
    assert recomputed == {f"dragon{n:02}.ply" for n in range(copies)} - done
    reference = tmp_path / "reference.ply"
    assert cli.main(["ao", str(default_mesh_path()), str(reference), *FAST, "--quiet"]) == 0
    for number in range(copies):
        assert (out / f"dragon{number:02}.ply").read_bytes() == reference.read_bytes()


def test_ctrl_c_stops_the_local_workers_at_once_and_removes_their_staging_folders(tmp_path):
    folder, out = tmp_path / "in", tmp_path / "out"
    folder.mkdir()
    for number in range(6):
        (folder / f"dragon{number}.ply").symlink_to(default_mesh_path())
    run = subprocess.Popen([sys.executable, "-m", "vbao_mesh", "batch", str(folder), "-o",
                            str(out), "--viewpoints", "162", "--resolution", "320x240",
                            "--quiet", "--workers", "1"], start_new_session=True,
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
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
    (False, or None past a budget of 0 bytes): the views go over the workers twice."""
    monkeypatch.setattr(api, "KEEP_COUNTS_BYTES", 0)
    vertices, faces = shapes.tiled_cube(8)
    options = dict(viewpoints=162, resolution=(64, 48), importance=np.linspace(1, 2, 162))
    split = vbao_mesh.compute(vertices, faces, **options, client=client, keep_counts=keep_counts)
    local = vbao_mesh.compute(vertices, faces, **options, keep_counts=True)
    assert split.pixel_counts is None
    for name in CHANNEL:
        assert getattr(split, name).tobytes() == getattr(local, name).tobytes(), name
    assert split.mi == local.mi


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
