"""`vbao` loads a subcommand's module only when that subcommand is chosen: `vbao --help`, bare
`vbao` and an unknown command load no subcommand and no heavy library, `vbao --version` only the
OpenCL layer that finds the device it names, and `vbao COMMAND --help` no subcommand module but
its own and those it imports. What each prints is what the parser with every subcommand loaded
(the one docs/cli.md's reference is generated from) prints. Each run is `python -m vbao_mesh` in
a fresh interpreter (this one has imported everything already), which names the modules it
loaded as it exits."""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import pytest

from test_layers import SOURCES, imported_modules
from test_package_import import HEAVY
from vbao_mesh.cli.main import build_parser, main
from vbao_mesh.cli.reference import subcommands

COLUMNS = "100"  # the width every help text here is formatted at, in the child and here
FULL = subcommands(build_parser())   # name -> (summary, parser), every module loaded
COMMANDS = {name: parser.get_default("run").__module__ for name, (_, parser) in FULL.items()}


# `python -m vbao_mesh`, then, at the interpreter's exit, one line naming every module loaded
CHILD = ("import atexit, json, runpy, sys\n"
         "atexit.register(lambda: print(MARK + json.dumps(sorted(sys.modules)), file=sys.stderr))\n"
         "runpy.run_module('vbao_mesh', run_name='__main__', alter_sys=True)\n")
MARK = "modules loaded: "


def vbao(*argv: str) -> tuple[subprocess.CompletedProcess, set[str]]:
    """`vbao argv` run as `python -m vbao_mesh`, and every module it loaded (its stderr without
    the line that names them)."""
    run = subprocess.run([sys.executable, "-c", f"MARK = {MARK!r}\n{CHILD}", *argv],
                         capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, COLUMNS=COLUMNS))
    head, mark, loaded = run.stderr.rpartition(MARK)
    assert mark, f"no line naming the modules loaded: {run.stderr}"
    run.stderr = head
    return run, set(json.loads(loaded))


def heavy(loaded: set[str]) -> list[str]:
    return sorted(name for name in HEAVY if name in loaded)


def subcommand_modules(loaded: set[str]) -> list[str]:
    return sorted(set(COMMANDS.values()) & loaded)


def imports_of(module: str) -> set[str]:
    """`module` and every vbao_mesh module it imports, directly or through others, read from
    the sources (imports inside functions count too)."""
    found, todo = set(), [module]
    while todo:
        name = todo.pop()
        if name in found or name not in SOURCES:
            continue
        found.add(name)
        path = SOURCES[name]
        todo += imported_modules(path.read_text(), name, path.name == "__init__.py")
    return found


def full_help(parser: argparse.ArgumentParser, monkeypatch) -> str:
    monkeypatch.setenv("COLUMNS", COLUMNS)
    return parser.format_help()


@pytest.mark.parametrize("argv, code", [(["--help"], 0), ([], 2), (["no-such-command"], 2),
                                        (["--no-such-option"], 2)])
def test_the_command_list_and_usage_errors_load_no_subcommand_and_no_heavy_library(
        argv, code, monkeypatch):
    run, loaded = vbao(*argv)
    assert run.returncode == code, run.stderr
    assert heavy(loaded) == [] and subcommand_modules(loaded) == []
    if argv == ["--help"]:
        assert run.stdout == full_help(build_parser(), monkeypatch) and run.stderr == ""
    elif argv == ["no-such-command"]:   # every command named, in the order `vbao -h` lists
        assert run.stdout == "" and run.stderr == (
            "vbao: error: argument COMMAND: invalid choice: 'no-such-command' "
            f"(choose from {', '.join(map(repr, FULL))})\n")
    elif argv:
        assert run.stdout == "" and run.stderr == ("vbao: error: the following arguments are "
                                                   "required: COMMAND\n")


def test_version_loads_only_the_opencl_layer_that_finds_the_device_it_names():
    """--version names the device a run uses: that takes pyopencl (and numpy, which pyopencl
    imports), and nothing of MeshLab, Dask, SciPy or any subcommand but `devices`, where the
    device line is made."""
    run, loaded = vbao("--version")
    assert run.returncode == 0 and run.stdout.startswith("vbao ") and "OpenCL device" in run.stdout
    assert heavy(loaded) == ["numpy", "pyopencl"]
    assert subcommand_modules(loaded) == ["vbao_mesh.cli.devices"]


# a command whose module loads OpenCL alone; one of four commands of one module; one whose
# module imports two others' (each child loads a subcommand's libraries: seconds, so not all)
@pytest.mark.parametrize("name", ["devices", "render", "batch"])
def test_a_commands_help_loads_no_subcommand_module_but_its_own_and_those_it_imports(
        name, monkeypatch):
    run, loaded = vbao(name, "--help")
    assert run.returncode == 0 and run.stderr == "", run.stderr
    assert run.stdout == full_help(FULL[name][1], monkeypatch)
    assert subcommand_modules(loaded) == sorted(set(COMMANDS.values())
                                                & imports_of(COMMANDS[name]))
    if name == "devices":   # OpenCL alone: no MeshLab, Dask, SciPy or pictures
        assert heavy(loaded) == ["numpy", "pyopencl"]


def test_devices_run_loads_only_the_opencl_layer():
    """`vbao devices` itself (not its help) lists the devices through pyopencl alone: the
    handling of SIGTERM and SIGHUP that every run is wrapped in loads no MeshLab."""
    run, loaded = vbao("devices")
    assert run.returncode == 0 and "default: " in run.stdout, run.stderr
    assert heavy(loaded) == ["numpy", "pyopencl"]
    assert subcommand_modules(loaded) == ["vbao_mesh.cli.devices"]


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_a_commands_help_made_alone_is_what_the_parser_of_every_command_prints(
        name, monkeypatch, capsys):
    """`vbao NAME --help` makes NAME's parser alone (its module's parsers), here in one
    process; its text is that of the same command in the parser docs/cli.md is made from."""
    expected = full_help(FULL[name][1], monkeypatch)
    with pytest.raises(SystemExit) as exit:
        main([name, "--help"])
    assert exit.value.code == 0 and capsys.readouterr().out == expected


def test_a_commands_bad_option_is_one_line_and_exit_2_naming_the_command(capsys):
    run, loaded = vbao("devices", "--no-such-option")
    assert run.returncode == 2 and run.stdout == ""
    assert run.stderr == "vbao: error: unrecognized arguments: --no-such-option\n"
    assert subcommand_modules(loaded) == ["vbao_mesh.cli.devices"]
    with pytest.raises(SystemExit) as exit:
        main(["ao"])
    assert exit.value.code == 2
    assert capsys.readouterr().err == ("vbao ao: error: the following arguments are required: "
                                       "PATH\n")
