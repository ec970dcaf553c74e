"""What a person sees while a subcommand runs and after: the progress bar and the summary."""
from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Callable, Iterator

import numpy as np
from tqdm import tqdm

from ..engine.api import Result, compute
from ..engine.levels import settled
from .options import compute_options, map_options


def describe(report: dict) -> str:
    """The few lines a person wants after a run, from the filter's report."""
    direction = ", ".join(f"{x:+.3f}" for x in report["best_viewpoint_direction"])
    width, height = report["resolution"]
    return (f"faces {report['faces']}, views {report['viewpoints']}, {width}x{height} px, "
            f"{report['seconds']:.2f} s\n"
            f"I(V,O) = {report['mutual_information']:.4f} bits; best viewpoint "
            f"{report['best_viewpoint']} (direction {direction}); "
            f"unseen faces {report['unseen_faces']}"
            + (f"; views that see nothing {len(report['blind_views'])}"
               if report["blind_views"] else "")
            + (f"\n{levels_reached(report)}" if report.get("quality") is not None else ""))


def levels_reached(report: dict) -> str:
    """The line of a run with a quality target: the level it reached and the error estimated
    for its map from how far the map moved between levels."""
    error = report["estimated_error"]
    estimate = ("no level below to compare" if error is None else
                f"estimated error {error[0]:.4f} on average, {error[1]:.4f} at the 99th "
                "percentile")
    short = "" if error is not None and settled(error, report["quality"]) else (
        "; the target is not reached within the views allowed (--viewpoints)")
    return (f"quality {report['quality']:g}: level {report['level']} "
            f"({report['viewpoints']} views), {estimate}{short}")


@contextlib.contextmanager
def progress_bar(enabled: bool) -> Iterator[Callable[[int, int], None] | None]:
    """A progress(views_done, views_total) callback drawing a bar on stderr, or None. Every
    batch of views redraws it (batches are few): a run may be over in a tenth of a second."""
    if not enabled:
        yield None
        return
    with tqdm(unit="view", file=sys.stderr, leave=False, dynamic_ncols=True,
              mininterval=0) as bar:
        def update(done: int, total: int) -> None:
            bar.total = total
            bar.update(done - bar.n)
        yield update


class Steps:
    """A bar on stderr that names the step under way (reading, writing: each may take seconds
    on a big mesh) and fills with the views while they are rasterised."""

    def __init__(self, bar: tqdm) -> None:
        self.bar = bar

    def step(self, text: str) -> None:
        self.bar.set_description_str(text)
        self.bar.refresh()

    def views(self, done: int, total: int) -> None:
        self.bar.total = total
        self.bar.update(done - self.bar.n)
        if done == total:
            self.step("writing the map into the mesh")

    def baking(self, step: str, done: float, total: float) -> None:
        """A bake's progress(step, done, total): the unwrap's seconds against its bound, then
        the views."""
        if step == "views":
            self.views(int(done), int(total))
        else:
            self.step(f"{step} {done:.0f} s of at most {total:.0f} s")


@contextlib.contextmanager
def steps_bar(enabled: bool) -> Iterator[Steps | None]:
    """`Steps` drawing on stderr, or None when not enabled."""
    if not enabled:
        yield None
        return
    with tqdm(unit="view", file=sys.stderr, leave=False, dynamic_ncols=True,
              mininterval=0) as bar:
        yield Steps(bar)


def wants_bar(args: argparse.Namespace) -> bool:
    return not args.quiet and sys.stderr.isatty()


def computed(vertices: np.ndarray, faces: np.ndarray, args: argparse.Namespace, *,
             view_measures: bool = False) -> Result:
    """`compute` with the shared options (and --clip where the subcommand has it), drawing a
    progress bar unless --quiet; with `view_measures` (the command reads VMI, PMI(v) or the
    best view) a streamed run's second pass is made inside the same bar (views V..2V of 2V)."""
    options = map_options(args) if "clip" in args else compute_options(args)
    with progress_bar(wants_bar(args)) as progress:
        result = compute(vertices, faces, **options, progress=progress)
        if view_measures:
            result.channel.view_measures.made(progress)
        return result
