"""`vbao batch`: `vbao ao -o DIR` for many meshes, one task per file on a Dask cluster."""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import glob
import json
import os
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

from tqdm import tqdm

from ..meshlab.output import (check_mesh_format, check_target, check_utf8_name,
                              remove_stale_staging, resolved)
from .batch_report import (Report, check_report, inode, landed_record, opened_report, placed_since,
                           recorded_outputs)
from .ao import convert_one
from .bake import (BAKE_DEFAULTS, add_bake_options, bake_one, bake_options,
                   check_bake_options)
from .options import (EXIT_INPUT, EXIT_OK, add_ao_options, at_least_one, check_ao_options,
                      filter_options, one_line, plain_extension)
from .progress import wants_bar

REPORT_NAME = "vbao-batch.jsonl"
# what a folder's files are read as: the triangle-mesh formats pymeshlab reads
MESH_SUFFIXES = frozenset(".ply .obj .off .stl .3ds .dae .ctm .gltf .glb .wrl .x3d .x3dv .vmi "
                          ".ptx .gts .tri .asc".split())


def add_parsers(commands: argparse._SubParsersAction) -> None:
    batch = commands.add_parser(
        "batch",
        description="vbao ao -o DIR for many meshes: each INPUT is one task that a worker "
                    "reads, computes and writes through a staging folder; one failure never "
                    "stops the rest. A JSON-lines report gets one record per input as it "
                    "finishes. Exit 0 when every input succeeds, 2 when any failed. Each "
                    "contact with an existing scheduler waits at most $VBAO_SCHEDULER_TIMEOUT "
                    "seconds (default 10).")
    batch.add_argument("inputs", nargs="+", metavar="INPUT",
                       help="mesh files, folders (the mesh files directly inside) or quoted "
                            "glob patterns (** for subfolders)")
    batch.add_argument("-o", "--output-dir", required=True, metavar="DIR",
                       help="write each INPUT to DIR/<input name>.<format> (DIR is created)")
    batch.add_argument("--format", default=None, metavar="EXT", type=plain_extension,
                       help="output extension; default ply, or glb with --bake")
    add_ao_options(batch, "run the inputs; default a local cluster")
    batch.add_argument("--bake", action="store_true",
                       help="bake each INPUT's map into a texture instead, as `vbao bake` "
                            "does (--format glb, obj or png), with the options below")
    add_bake_options(batch)
    batch.add_argument("--workers", type=at_least_one, metavar="N",
                       help="processes of the local cluster, one thread each, the cores "
                            "shared out among them; at most the cores, default one per core")
    batch.add_argument("--report", metavar="FILE",
                       help="JSON-lines report, one record per input, locked while the batch "
                            "runs (never an input nor an output); default "
                            f"DIR/{REPORT_NAME}")
    batch.add_argument("--resume", action="store_true",
                       help="skip inputs whose outputs exist (only finished outputs ever "
                            "exist) and append to the report; an output without a record "
                            "gets one from the output itself")
    batch.set_defaults(run=run)


def expanded_inputs(patterns: list[str], leave_out: tuple[Path, ...] = ()) -> list[Path]:
    """The files named by `patterns`, in order and each real file once (links followed, so a
    loop of them adds nothing): a file, the mesh files directly inside a folder (not hidden,
    sorted), or the files a glob pattern matches (sorted). What a folder or a pattern finds
    inside a `leave_out` folder, or a `leave_out` file itself, is left out: a batch never takes
    its own outputs or report as inputs."""
    found: dict[Path, Path] = {}
    left_out = [resolved(path) for path in leave_out]
    for pattern in patterns:
        path = Path(pattern)
        if path.is_file():
            found.setdefault(resolved(path), path)
            continue
        if path.is_dir():
            matches = sorted(p for p in path.iterdir() if p.suffix.lower() in MESH_SUFFIXES
                             and not p.name.startswith(".") and p.is_file())
        else:
            matches = sorted(Path(p) for p in glob.glob(pattern, recursive=True)
                             if Path(p).is_file())
            if not matches:
                raise ValueError(f"{pattern}: no such file or folder, and no file matches it")
        for match in matches:
            real = resolved(match)
            if not any(real == other or other in real.parents for other in left_out):
                found.setdefault(real, match)
    return list(found.values())


@dataclasses.dataclass
class Plan:
    """What a batch does: the (input, output) pairs to run and the inputs `--resume` skips."""

    pending: list[tuple[Path, Path]]
    skipped: list[tuple[Path, Path]]


def planned(args: argparse.Namespace, folder: Path, report: Path) -> Plan:
    """Every input's output in `folder`, checked up front like `vbao ao` (a folder not made
    yet holds nothing to check), and the report against them all; with --resume, the inputs
    whose outputs exist are skipped."""
    if args.bake:
        check_bake_options(args, folder / f"*.{args.format}")
    else:
        check_mesh_format(folder / f"*.{args.format}")
    inputs = expanded_inputs(args.inputs, leave_out=(folder, report))
    pairs = [(source, folder / f"{source.stem}.{args.format}") for source in inputs]
    names = [target.name for _, target in pairs]
    if len(set(names)) != len(names):
        raise ValueError(f"{folder}: two inputs would write the same output name there")
    for _, target in pairs:
        check_utf8_name(target)
    check_report(report, inputs, [target for _, target in pairs])
    plan = Plan([], [])
    for source, target in pairs:
        if args.resume and target.exists():
            plan.skipped.append((source, target))
        else:
            if folder.is_dir():
                check_target(target, (), args.force)
            plan.pending.append((source, target))
    return plan


def convert_task(options: dict, force: bool, source: str, target: str) -> dict:
    """On a worker: `vbao ao` of one input with meshlab.apply's `options` (never over the input
    itself; the coordinator has checked every output against every input)."""
    return convert_one(Path(source), Path(target), options, inputs=[Path(source)], force=force)


def bake_task(options: dict, force: bool, source: str, target: str) -> dict:
    """On a worker: `vbao bake` of one input with bake_options' `options`."""
    return bake_one(Path(source), Path(target), options, inputs=[Path(source)], force=force)


AO_ONLY = (("importance", None), ("colour", None), ("mark_unseen", False),
           ("face_quality", "pmi"), ("vertex_colour", "grey"))  # options no bake takes


def batch_work(args: argparse.Namespace) -> Callable[[str, str], dict]:
    """work(input, output) of the batch: a `vbao ao` or, with --bake, a `vbao bake` of one
    input; ValueError for an option of the one given to the other."""
    if not args.bake:
        return functools.partial(convert_task, absolute_paths(filter_options(args)), args.force)
    for name, default in AO_ONLY:
        if getattr(args, name) != default:
            raise ValueError(f"--{name.replace('_', '-')} writes the map into a mesh; --bake "
                             "writes a texture")
    return functools.partial(bake_task, bake_options(args), args.force)


@contextlib.contextmanager
def staging_cleared(folder: Path) -> Iterator[None]:
    """Afterwards, remove the staging folders that workers of this host stopped mid-write left
    in `folder` (local ones by Ctrl-C, any killed): those whose pid is gone. A worker that
    is alive, or of another host, keeps its own."""
    try:
        yield
    finally:
        remove_stale_staging(folder)


@contextlib.contextmanager
def output_folder(folder: Path) -> Iterator[None]:
    """`folder` made (with its parents) for the block; a folder this made is removed again
    when the block fails and leaves it empty (a scheduler that did not answer leaves nothing
    behind)."""
    made = not os.path.lexists(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"{folder}: cannot make the folder ({error.strerror})") from None
    try:
        yield
    except BaseException:
        if made:
            with contextlib.suppress(OSError):   # not empty: it holds what the batch wrote
                folder.rmdir()
        raise


def run(args: argparse.Namespace) -> int:
    folder = Path(args.output_dir)
    report_path = Path(args.report) if args.report else folder / REPORT_NAME
    if args.scheduler is not None and args.workers is not None:
        raise ValueError("--workers sizes a local cluster; an existing one (--scheduler) "
                         "keeps its own workers")
    cores = os.cpu_count() or 1
    if args.workers is not None and args.workers > cores:
        raise ValueError(f"--workers {args.workers}: more than this machine's {cores} cores "
                         "(each worker takes a share of them)")
    if args.format is None:
        args.format = "glb" if args.bake else "ply"
    if not args.bake:
        for name in ("size", "padding", "uv", "into", "bits", "strict"):
            if getattr(args, name) != BAKE_DEFAULTS[name]:
                raise ValueError(f"--{name} is an option of a bake; add --bake")
    check_ao_options(args)
    work = batch_work(args)
    plan = planned(args, folder, report_path)
    records: list[dict] = []
    inputs = [source for source, _ in plan.pending + plan.skipped]
    with output_folder(folder), opened_report(report_path, args, inputs) as report:
        recorded = recorded_outputs(report_path) if plan.skipped else set()
        for source, target in plan.skipped:
            records.append(
                {"input": str(source), "output": str(target), "status": "skipped",
                 "error": None, "seconds": None, "faces": None, "worker": None}
                if str(target) in recorded else landed_record(source, target))
            report.append(records[-1])
        if plan.pending:
            convert_pending(args, work, plan.pending, report, records)
    failed = [record for record in records if record["status"] == "failed"]
    skipped = sum(record["status"] == "skipped" for record in records)
    landed = sum(bool(record.get("from_output")) for record in records)
    if args.json:
        print(json.dumps(records, indent=2))
    elif not args.quiet:
        print(f"{len(records) - len(failed) - skipped - landed} written, {len(failed)} failed, "
              f"{skipped} skipped, {landed} recorded from their outputs; report {report_path}")
    return EXIT_INPUT if failed or report.failed else EXIT_OK


def absolute_paths(options: dict) -> dict:
    """meshlab.apply's `options` with the files they name (an importance weight file, a colour
    image) made absolute: a worker may run in another folder."""
    return {**options, **{key: str(Path(options[key]).absolute()) for key in ("importance",
                                                                            "colour")
                          if isinstance(options[key], str) and Path(options[key]).exists()}}


def convert_pending(args: argparse.Namespace, work: Callable[[str, str], dict],
                    pairs: list[tuple[Path, Path]], report: Report, records: list[dict]
                    ) -> None:
    """Run work(input, output) of `pairs` on the cluster, appending each record to `report`
    and `records` as it comes, failures on stderr, and a bar of files done with faces per
    second. An output found placed since this started (`placed_since`: absent then, or
    another inode) by a task that failed for it (a retry after its worker died having placed
    it, a task lost with its worker or the scheduler) is the task's own: recorded from the
    output, "ok". With --force, an output there before and never replaced stays "failed"."""
    from ..cluster.batch import convert_all  # dask loads only where a cluster is used
    from ..cluster.client import cluster_client, contact_seconds
    before = {target: inode(target, follow=False) for _, target in pairs}
    with staging_cleared(Path(args.output_dir)), \
            cluster_client(args.scheduler, args.workers) as client, \
            tqdm(total=len(pairs), unit="file", file=sys.stderr, dynamic_ncols=True,
                 disable=not wants_bar(args)) as bar:
        start, faces = time.perf_counter(), 0

        def finished(record: dict) -> None:
            nonlocal faces
            target = Path(record["output"])
            if record["status"] == "failed" and placed_since(target, before[target]):
                record = {**landed_record(Path(record["input"]), target),
                          "worker": record.get("worker")}
            report.append(record)
            records.append(record)
            if record["status"] == "failed":
                named = Path(record["input"]).name in record["error"]
                tqdm.write(one_line(f"vbao: error: {'' if named else record['input'] + ': '}"
                                    f"{record['error']}"), file=sys.stderr)
            faces += record["faces"] or 0
            bar.set_postfix_str(f"{faces / (time.perf_counter() - start):,.0f} faces/s",
                                refresh=False)
            bar.update()
        convert_all(client, pairs, work, finished, contact_seconds())
