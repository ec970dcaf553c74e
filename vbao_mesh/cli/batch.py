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
from typing import IO

from tqdm import tqdm

from ..meshlab.output import check_target, remove_stale_staging
from .ao import convert_one
from .options import EXIT_INPUT, EXIT_OK, add_ao_options, at_least_one, filter_options
from .progress import wants_bar

REPORT_NAME = "vbao-batch.jsonl"
# what a folder's files are read as: the triangle-mesh formats pymeshlab reads
MESH_SUFFIXES = frozenset(".ply .obj .off .stl .3ds .dae .ctm .gltf .glb .wrl .x3d .x3dv .vmi "
                          ".ptx .gts .tri .asc".split())


def add_parser(commands: argparse._SubParsersAction) -> None:
    batch = commands.add_parser(
        "batch", help="compute the occlusion map of many meshes on a Dask cluster",
        description="vbao ao -o DIR for many meshes: each INPUT is one task that a worker "
                    "reads, computes and writes through a staging folder; one failure never "
                    "stops the rest. A JSON-lines report gets one record per input as it "
                    "finishes. Exit 0 when every input succeeds, 2 when any failed.")
    batch.add_argument("inputs", nargs="+", metavar="INPUT",
                       help="mesh files, folders (the mesh files directly inside) or quoted "
                            "glob patterns (** for subfolders)")
    batch.add_argument("-o", "--output-dir", required=True, metavar="DIR",
                       help="write each INPUT to DIR/<input name>.<format> (DIR is created)")
    batch.add_argument("--format", default="ply", metavar="EXT",
                       help="output extension; default ply")
    add_ao_options(batch, "run the inputs; default a local cluster")
    batch.add_argument("--workers", type=at_least_one, metavar="N",
                       help="processes of the local cluster, one thread each, the cores "
                            "shared out among them; default one per core")
    batch.add_argument("--report", metavar="FILE",
                       help=f"JSON-lines report, one record per input; default DIR/{REPORT_NAME}")
    batch.add_argument("--resume", action="store_true",
                       help="skip inputs whose outputs exist (only finished outputs ever "
                            "exist) and append to the report")
    batch.set_defaults(run=run)


def expanded_inputs(patterns: list[str]) -> list[Path]:
    """The files named by `patterns`, in order and once each: a file, the mesh files directly
    inside a folder (not hidden, sorted), or the files a glob pattern matches (sorted)."""
    found: dict[Path, Path] = {}
    for pattern in patterns:
        path = Path(pattern)
        if path.is_dir():
            matches = sorted(p for p in path.iterdir() if p.suffix.lower() in MESH_SUFFIXES
                             and not p.name.startswith(".") and p.is_file())
        elif path.is_file():
            matches = [path]
        else:
            matches = sorted(Path(p) for p in glob.glob(pattern, recursive=True)
                             if Path(p).is_file())
            if not matches:
                raise ValueError(f"{pattern}: no such file or folder, and no file matches it")
        for match in matches:
            found.setdefault(match.absolute(), match)
    return list(found.values())


@dataclasses.dataclass
class Plan:
    """What a batch does: the (input, output) pairs to run and the inputs `--resume` skips."""

    pending: list[tuple[Path, Path]]
    skipped: list[tuple[Path, Path]]


def planned(args: argparse.Namespace, folder: Path, report: Path) -> Plan:
    """Every input's output in `folder`, checked up front like `vbao ao` (a folder not made
    yet holds nothing to check); with --resume, the inputs whose outputs exist are skipped."""
    inputs = expanded_inputs(args.inputs)
    pairs = [(source, folder / f"{source.stem}.{args.format.lstrip('.')}") for source in inputs]
    names = [target.name for _, target in pairs]
    if len(set(names)) != len(names):
        raise ValueError(f"two inputs would write the same output name in {folder}")
    resolved = {source.resolve() for source in inputs}  # a set: 10^5 inputs check in O(n)
    for path in (report, *(target for _, target in pairs)):
        if path.resolve() in resolved:
            raise ValueError(f"{path}: is an input; refusing to write over it")
    plan = Plan([], [])
    for source, target in pairs:
        if args.resume and target.exists():
            plan.skipped.append((source, target))
        else:
            if folder.is_dir():
                check_target(target, (), args.force)
            plan.pending.append((source, target))
    return plan


def append_record(report: IO[str], record: dict) -> None:
    """One JSON line in `report`, flushed at once: a run killed later keeps every line."""
    report.write(json.dumps(record) + "\n")
    report.flush()


@contextlib.contextmanager
def opened_report(path: Path, args: argparse.Namespace) -> Iterator[IO[str]]:
    """The report, appended to with --resume, else new (or replaced with --force); never
    through a symbolic link."""
    if path.is_symlink():
        raise ValueError(f"{path}: is a symbolic link; refusing to write the report through it")
    if path.exists() and not (args.resume or args.force):
        raise ValueError(f"{path}: exists; use --resume to add to it or --force to replace it")
    mode = os.O_WRONLY | os.O_CREAT | os.O_NOFOLLOW | (os.O_APPEND if args.resume
                                                         else os.O_TRUNC)
    try:
        descriptor = os.open(path, mode, 0o644)
    except OSError as error:
        raise ValueError(f"{path}: cannot write the report ({error.strerror})") from None
    with os.fdopen(descriptor, "w", encoding="utf-8") as report:
        yield report


def convert_task(options: dict, force: bool, source: str, target: str) -> dict:
    """On a worker: `vbao ao` of one input with meshlab.apply's `options` (never over the input
    itself; the coordinator has checked every output against every input)."""
    return convert_one(Path(source), Path(target), options, inputs=[Path(source)], force=force)


@contextlib.contextmanager
def staging_cleared(folder: Path, local: bool) -> Iterator[None]:
    """Afterwards, remove the staging folders that local workers stopped mid-write (by Ctrl-C,
    or killed for memory) left in `folder`: the local cluster has closed, so their pids are
    gone. Workers of an existing cluster finish a running task, interrupted or not, and clear
    their own."""
    try:
        yield
    finally:
        if local:
            remove_stale_staging(folder)


def run(args: argparse.Namespace) -> int:
    folder = Path(args.output_dir)
    report_path = Path(args.report) if args.report else folder / REPORT_NAME
    if args.scheduler is not None and args.workers is not None:
        raise ValueError("--workers sizes a local cluster; an existing one (--scheduler) "
                         "keeps its own workers")
    plan = planned(args, folder, report_path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise ValueError(f"{folder}: cannot make the folder ({error.strerror})") from None
    records: list[dict] = []
    work = functools.partial(convert_task, filter_options(args), args.force)
    with opened_report(report_path, args) as report:
        for source, target in plan.skipped:
            records.append({"input": str(source), "output": str(target), "status": "skipped",
                            "error": None, "seconds": None, "faces": None, "worker": None})
            append_record(report, records[-1])
        if plan.pending:
            convert_pending(args, work, plan.pending, report, records)
    failed = [record for record in records if record["status"] == "failed"]
    if args.json:
        print(json.dumps(records, indent=2))
    elif not args.quiet:
        print(f"{len(records) - len(failed) - len(plan.skipped)} written, {len(failed)} failed, "
              f"{len(plan.skipped)} skipped; report {report_path}")
    return EXIT_INPUT if failed else EXIT_OK


def convert_pending(args: argparse.Namespace, work: Callable[[str, str], dict],
                    pairs: list[tuple[Path, Path]], report: IO[str], records: list[dict]
                    ) -> None:
    """Run work(input, output) of `pairs` on the cluster, appending each record to `report`
    and `records` as it comes, failures on stderr, and a bar of files done with faces per
    second."""
    from ..cluster.batch import convert_all  # dask loads only where a cluster is used
    from ..cluster.client import cluster_client
    with staging_cleared(Path(args.output_dir), args.scheduler is None), \
            cluster_client(args.scheduler, args.workers) as client, \
            tqdm(total=len(pairs), unit="file", file=sys.stderr, dynamic_ncols=True,
                 disable=not wants_bar(args)) as bar:
        start, faces = time.perf_counter(), 0

        def finished(record: dict) -> None:
            nonlocal faces
            append_record(report, record)
            records.append(record)
            if record["status"] == "failed":
                named = Path(record["input"]).name in record["error"]
                tqdm.write(f"vbao: error: {'' if named else record['input'] + ': '}"
                           f"{record['error']}", file=sys.stderr)
            faces += record["faces"] or 0
            bar.set_postfix_str(f"{faces / (time.perf_counter() - start):,.0f} faces/s",
                                refresh=False)
            bar.update()
        convert_all(client, pairs, work, finished)
