"""The `vbao` command line: one subcommand per module, loaded only when that subcommand is
chosen (`vbao --help` and `vbao --version` load none of them). Exit codes: 0 success, 2 usage or input
error (bare `vbao` prints the usage and exits 2; a bad VBAO_* setting, every command), 1
internal error, 130 interrupted (Ctrl-C), 143 and 129 stopped by SIGTERM and SIGHUP (which
stop it as Ctrl-C does, cleaning up)."""
from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
import traceback
import warnings
from collections.abc import Iterator, Mapping
from types import ModuleType

from .. import __version__
from ..settings import check_environment
from ..signals import interrupts_ignored, terminated_by, terminations_as_interrupts
from .errors import EXIT_INPUT, EXIT_INTERNAL, one_line

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report a process Ctrl-C stopped
OPENCL = "vbao_mesh.engine.opencl"  # the module that runs kernels: none ran where it is not loaded

# Every subcommand, in the order `vbao -h` lists it: the module of this package whose
# add_parsers(commands) makes its parser (loaded only when the subcommand is chosen, or when every
# parser is asked for: docs/cli.md's reference), and the summary `vbao -h` gives it.
COMMANDS = {
    "demo": ("demo", "run on the bundled dragon and print a summary"),
    "ao": ("ao", "compute the occlusion map of meshes and write them"),
    "bake": ("bake", "bake the occlusion map into a texture: .glb, .obj or .png"),
    "batch": ("batch", "compute the occlusion map of many meshes on a Dask cluster"),
    "script": ("script", "run a MeshLab .mlx filter script that may use our filter"),
    "views": ("views", "rank the viewpoints and print cameras for the best ones"),
    "clean": ("clean", "remove the faces no viewpoint sees"),
    "bench": ("bench", "time the paper's Table 1 grid"),
    "devices": ("devices", "list the OpenCL devices and the one vbao uses"),
    "render": ("pictures", "draw one view of a mesh's AO as a PNG"),
    "sphere": ("pictures", "draw the viewpoint sphere coloured by PMI(v)"),
    "compare": ("pictures", "viewpoint-based AO beside MeshLab's classic AO"),
    "grid": ("pictures", "AO maps over resolutions x viewpoint counts (Figure 5)"),
}


class Parser(argparse.ArgumentParser):
    """argparse with errors as one line on stderr and exit code 2."""

    def error(self, message: str):
        print(f"{self.prog}: error: {one_line(message)}", file=sys.stderr)
        sys.exit(EXIT_INPUT)


class VersionAction(argparse.Action):
    """--version: vbao's version and the default OpenCL device, found only when asked."""

    def __init__(self, option_strings, dest, **kwargs):
        super().__init__(option_strings, dest, nargs=0, default=argparse.SUPPRESS, **kwargs)

    def __call__(self, parser, namespace, values, option_string=None):
        from .devices import default_device_line   # OpenCL, loaded only when asked
        print(f"vbao {__version__}; {default_device_line()}")
        parser.exit()


class Parsers(Mapping):
    """Each subcommand's name -> its parser, made (its module loaded) when first asked for."""

    def __init__(self, commands: Commands) -> None:
        self.commands = commands
        self.made: dict[str, argparse.ArgumentParser] = {}

    def __getitem__(self, name: str) -> argparse.ArgumentParser:
        if name not in self.made:
            module = COMMANDS[name][0]   # KeyError for no subcommand, as argparse expects
            importlib.import_module(f".{module}", __package__).add_parsers(self.commands)
        return self.made[name]

    def __contains__(self, name: object) -> bool:
        return name in COMMANDS   # asking loads nothing

    def __iter__(self) -> Iterator[str]:
        return iter(COMMANDS)

    def __len__(self) -> int:
        return len(COMMANDS)


class Commands(argparse._SubParsersAction):
    """The subcommands of COMMANDS, listed with their summaries at once; the parser of one is
    made by its module when it is chosen (argparse asks `choices` for it)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self._name_parser_map = self.choices = Parsers(self)
        self._choices_actions.extend(self._ChoicesPseudoAction(name, (), summary)
                                     for name, (_, summary) in COMMANDS.items())

    def add_parser(self, name: str, **kwargs) -> argparse.ArgumentParser:
        """The parser of the subcommand `name` (its summary comes from COMMANDS)."""
        parser = self._parser_class(prog=f"{self._prog_prefix} {name}", **kwargs)
        self.choices.made[name] = parser
        return parser


def opencl_module() -> ModuleType | None:
    """The engine's OpenCL module where this process loaded it, else None: then no kernel ran
    and no thread waits on a device."""
    return sys.modules.get(OPENCL)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="vbao", description="Viewpoint-based ambient occlusion (González, Sbert, Feixas "
        "2008): PMI per face in face quality, AO in vertex quality and grey vertex colour.")
    parser.add_argument("--debug", action="store_true", help="show a traceback on errors")
    parser.add_argument("--version", action=VersionAction,
                        help="show the version and the OpenCL device a run uses, and exit")
    parser.add_subparsers(action=Commands, dest="command", required=True, metavar="COMMAND")
    return parser


def run(argv: list[str] | None = None) -> int:
    """`vbao` as a program: `main`'s exit status, and where a kernel was left running on a
    device (an interrupt, a kernel past its bound), the process ends at once with it
    (os._exit, output flushed): neither PoCL's threads nor a waiting thread hold its end.
    Once the command is over, Ctrl-C ends the process at once, as interrupted (SIG_DFL:
    no traceback from the interpreter's shutdown while it joins a library's threads)."""
    code = main(argv)
    opencl = opencl_module()
    if opencl is not None and opencl.kernels_left_running():
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        os._exit(code)
    signal.signal(signal.SIGINT, signal.SIG_DFL)
    return code


def main(argv: list[str] | None = None) -> int:
    try:
        check_environment()
    except ValueError as error:
        print(f"vbao: error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_INPUT
    parser = build_parser()
    if not (sys.argv[1:] if argv is None else argv):
        parser.print_help()
        return EXIT_INPUT
    try:
        args = parser.parse_args(argv)
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
    if not args.debug:
        warnings.simplefilter("ignore")  # library warnings are no errors of the user's
    try:
        with terminations_as_interrupts():   # SIGTERM and SIGHUP stop it as Ctrl-C does
            return args.run(args)
    except ValueError as error:
        if args.debug:
            traceback.print_exc()
        print(f"vbao: error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt as interrupt:
        with interrupts_ignored():   # a second Ctrl-C must not break this answer to the first
            opencl = opencl_module()
            if opencl is not None:
                opencl.stop_waiting()   # a thread still waiting on a device gives up
            print("vbao: interrupted", file=sys.stderr)
        terminated = terminated_by(interrupt)   # SIGTERM, SIGHUP: 128 + their number
        return EXIT_INTERRUPTED if terminated is None else 128 + terminated
    except Exception as error:  # noqa: BLE001 - one line for the user, traceback with --debug
        if args.debug:
            traceback.print_exc()
        print(f"vbao: internal error: {type(error).__name__}: {one_line(str(error))}",
              file=sys.stderr)
        return EXIT_INTERNAL
