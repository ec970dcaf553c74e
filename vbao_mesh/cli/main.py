"""The `vbao` command line: one subcommand per module. Exit codes: 0 success, 2 usage or input
error (bare `vbao` prints the usage and exits 2; a bad VBAO_* setting, every command), 1
internal error, 130 interrupted (Ctrl-C), 143 and 129 stopped by SIGTERM and SIGHUP (which
stop it as Ctrl-C does, cleaning up)."""
from __future__ import annotations

import argparse
import os
import signal
import sys
import traceback
import warnings

from .. import __version__
from . import ao, bake, batch, bench, clean, demo, devices, pictures, script, views
from ..engine.opencl import kernels_left_running, stop_waiting
from ..meshlab.output import terminations_as_interrupts
from ..settings import check_environment
from .options import EXIT_INPUT, EXIT_INTERNAL, one_line

EXIT_INTERRUPTED = 130  # 128 + SIGINT, as shells report a process Ctrl-C stopped
TERMINATIONS = ("SIGTERM", "SIGHUP")  # stop like Ctrl-C, with 128 + their number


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
        print(f"vbao {__version__}; {devices.default_device_line()}")
        parser.exit()


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
        prog="vbao", description="Viewpoint-based ambient occlusion (González, Sbert, Feixas "
        "2008): PMI per face in face quality, AO in vertex quality and grey vertex colour.")
    parser.add_argument("--debug", action="store_true", help="show a traceback on errors")
    parser.add_argument("--version", action=VersionAction,
                        help="show the version and the OpenCL device a run uses, and exit")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in (demo, ao, bake, batch, script, views, clean, bench, devices):
        module.add_parser(commands)
    pictures.add_parsers(commands)
    return parser


def run(argv: list[str] | None = None) -> int:
    """`vbao` as a program: `main`'s exit status, and where a kernel was left running on a
    device (an interrupt, a kernel past its bound), the process ends at once with it
    (os._exit, output flushed): neither PoCL's threads nor a waiting thread hold its end."""
    code = main(argv)
    if kernels_left_running():
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        os._exit(code)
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
        stop_waiting()   # a thread still waiting on a device gives up
        print("vbao: interrupted", file=sys.stderr)
        return 128 + signal.Signals[str(interrupt)] if str(interrupt) in TERMINATIONS \
            else EXIT_INTERRUPTED
    except Exception as error:  # noqa: BLE001 - one line for the user, traceback with --debug
        if args.debug:
            traceback.print_exc()
        print(f"vbao: internal error: {type(error).__name__}: {one_line(str(error))}",
              file=sys.stderr)
        return EXIT_INTERNAL
