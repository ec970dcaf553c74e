"""`vbao views`: the viewpoints ranked, with cameras ready to render the best ones."""
from __future__ import annotations

import argparse
import json

import numpy as np

from ..applications.saliency import viewpoint_saliency
from ..applications.views import (RANKINGS, best_views, checked_count, sphere_size,
                                  view_camera)
from ..engine.api import Result, compute
from ..meshlab import summary
from ..meshlab.meshfile import read_arrays
from .options import (EXIT_OK, add_channel_options, compute_options, errors_named,
                      refuse_clip)
from .progress import describe

RANKING_ORDER = dict(pmi="most PMI seen first", vmi="least VMI, the most representative, first",
                     saliency="most saliency seen first")


def add_parsers(commands: argparse._SubParsersAction) -> None:
    ranking = commands.add_parser(
        "views",
        description="Compute the viewpoint channel of a mesh and print its best views, each with "
                    "a camera ready to render it and its scores in bits.")
    ranking.add_argument("input", help="mesh file (any format pymeshlab reads)")
    ranking.add_argument("--n", type=int, default=4, metavar="N",
                         help="how many views to print, 1 to the number of viewpoints; default 4")
    ranking.add_argument("--by", choices=RANKINGS, default="pmi",
                         help="ranking: pmi = most PMI seen (formula 11), vmi = least viewpoint "
                              "mutual information (the most representative), saliency = most "
                              "viewpoint saliency; default pmi")
    ranking.add_argument("--json", action="store_true",
                         help="print JSON (one object, the views in rank order) instead of a table")
    add_channel_options(ranking)
    refuse_clip(ranking, "it ranks views by PMI(v), VMI and saliency")
    ranking.set_defaults(run=run)


def view_records(result: Result, views: np.ndarray) -> list[dict]:
    """Rank, index, direction, scores (bits; None where undefined) and camera of each view."""
    saliency = viewpoint_saliency(result)

    def number(value: float) -> float | None:
        return float(value) if np.isfinite(value) else None

    return [dict(rank=rank, view=int(v), direction=result.viewpoints[v].tolist(),
                 pmi=number(result.pmi_v[v]), vmi=number(result.vmi[v]),
                 saliency=number(saliency[v]), camera=view_camera(result, int(v)))
            for rank, v in enumerate(views, start=1)]


def views_table(records: list[dict], by: str) -> str:
    """The ranked views as a table a person reads; the cameras' shared settings once, below."""
    def triple(values: list[float]) -> str:
        return " ".join(f"{x:+10.4f}" for x in values)

    def score(value: float | None) -> str:
        return f"{value:9.4f}" if value is not None else f"{'-':>9}"

    lines = [f"views ranked by {by} ({RANKING_ORDER[by]}); PMI(v), VMI and saliency in bits",
             f"{'rank':>4} {'view':>5} {'PMI(v)':>9} {'VMI':>9} {'saliency':>9}  "
             f"{'eye x, y, z':>32}  {'up x, y, z':>32}"]
    lines += [f"{r['rank']:4d} {r['view']:5d} {score(r['pmi'])} {score(r['vmi'])} "
              f"{score(r['saliency'])}  {triple(r['camera']['eye'])}  {triple(r['camera']['up'])}"
              for r in records]
    camera = records[0]["camera"]
    projection = (f"orthographic, half-height {camera['half_height']:.4f}" if camera["orthographic"]
                  else f"vertical fov {camera['fovy_deg']:.4f} deg ({camera['fovy_rad']:.6f} rad)")
    lines.append(f"every camera: target {triple(camera['target']).strip()}, {projection}, "
                 f"image {camera['width']}x{camera['height']} px")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    with errors_named(args.input):
        vertices, faces = read_arrays(args.input)
    if (size := sphere_size(args.viewpoints)) is not None:  # before the work (and the device)
        checked_count(args.n, size)
    with errors_named(args.input):
        result = compute(vertices, faces, **compute_options(args), keep_counts=True)  # saliency
    records = view_records(result, best_views(result, args.n, args.by))
    if args.json:
        print(json.dumps(dict(input=str(args.input), faces=len(faces),
                              viewpoints=len(result.viewpoints), unseen_faces=result.unseen_faces,
                              mi=result.mi, by=args.by, views=records), indent=2))
    else:
        print(describe(summary(result)))
        print(views_table(records, args.by))
    return EXIT_OK
