"""`vbao script`: a MeshLab .mlx filter script that may use our filter, run by pymeshlab."""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ..meshlab import mlx
from ..meshlab.meshfile import load_meshset
from ..meshlab.output import check_mesh_format, check_target, save_mesh
from .options import EXIT_OK, add_mesh_in_and_out, errors_named
from .progress import describe, steps_bar, wants_bar


TEXTURED_FORMATS = (".ply", ".obj")   # the formats pymeshlab writes with UVs and a texture name


def shown_default(kind: str, default: str) -> str:
    """A parameter's default as the help shows it: an unset string is empty, anything else unset."""
    return default or ("empty" if kind == "RichString" else "unset")


def add_parsers(commands: argparse._SubParsersAction) -> None:
    script = commands.add_parser(
        "script",
        description=f"Run SCRIPT.mlx on INPUT and write OUTPUT. Steps named "
                    f"{mlx.FILTER_NAME!r} run our filter, steps named "
                    f"{mlx.BAKE_FILTER_NAME!r} our bake (its texture written beside OUTPUT, "
                    "which is then a .ply or .obj; parameters "
                    + ", ".join(mlx.BAKE_PARAMETERS) + "); every other step is a stock MeshLab "
                    "filter run by pymeshlab, old MeshLab names (1.3.3 to 2023.12) mapped to "
                    "today's. INPUT may be a point cloud if a step before our filter makes "
                    "faces. Our filter's parameters: "
                    + "; ".join(f"{name} ({kind}, default {shown_default(kind, default)}): {text}"
                                for name, (kind, default, text) in mlx.PARAMETERS.items()))
    script.add_argument("script", metavar="SCRIPT.mlx", help="MeshLab filter script")
    script.add_argument("--strict", action="store_true",
                        help="refuse parameters that MeshLab dropped without successor and "
                             "filters that do nothing today, instead of a warning each")
    script.add_argument("--no-limits", action="store_true",
                        help="lift the bounds on the work a stock step may ask for (1,000 "
                             "passes, 10,000 per element, 1,024 threads, 100,000,000 faces, "
                             "samples or grid cells); without it such a step is refused "
                             "before it runs")
    add_mesh_in_and_out(script)
    script.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    script = Path(args.script)
    with errors_named(script):
        steps = mlx.read_script(script, args.strict, limits=not args.no_limits)
    source, target = Path(args.input), Path(args.output)
    if any(step.ours for step in steps):
        check_mesh_format(target)
    if mlx.bakes(steps) and target.suffix.lower() not in TEXTURED_FORMATS:
        raise ValueError(f"{target}: a script that bakes a texture writes "
                         f"{' or '.join(TEXTURED_FORMATS)}, which keep UVs and the texture's "
                         "name")
    check_target(target, [source, script], args.force)
    with steps_bar(wants_bar(args)) as shown:
        announce = shown.step if shown else (lambda text: None)
        announce(f"reading {source.name}")
        meshset = load_meshset(source, points=True)
        face_colour = meshset.current_mesh().has_face_color() or mlx.marks_unseen(steps)
        with errors_named(script):
            mlx.check_layers(meshset, steps)
            for note in (note for step in steps for note in step.notes):
                print(f"vbao: warning: {script}: {note}", file=sys.stderr)
            reports = mlx.run_script(meshset, steps, progress=shown and shown.views,
                                     announce=shown and shown.step, limits=not args.no_limits)
        announce(f"writing {target.name}")
        save_mesh(meshset, target, inputs=[source, script], force=args.force,
                  face_colour=face_colour, textures_from=source,
                  held_textures=mlx.bakes(steps))
    if args.json:
        print(json.dumps({"input": str(source), "output": str(target), "steps": len(steps),
                          "warnings": [note for step in steps for note in step.notes],
                          "reports": reports}, indent=2))
    elif not args.quiet:
        print(f"{source} -> {target}: {len(steps)} steps")
        for report in reports:
            print(describe(report))
    return EXIT_OK
