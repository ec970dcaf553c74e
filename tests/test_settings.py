"""Settings from the environment: every VBAO_* variable vbao reads is checked on every command,
`--version` included; a value that is not a number, NaN, not positive, infinite or too large
for the platform's clocks and timers is one line naming the variable and what it accepts."""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import threading
from pathlib import Path

import pytest

import vbao_mesh
from vbao_mesh import cli, settings
from vbao_mesh.cli.main import build_parser

PACKAGE = Path(vbao_mesh.__file__).parent
BAD_SECONDS = ["abc", " ", "nan", "-nan", "-1", "0", "-0", "inf", "1e10", "1e400",
               str(threading.TIMEOUT_MAX), "3s", "0x10"]


def read_variables() -> set[str]:
    """Every VBAO_* name the package's source mentions."""
    return {name for path in PACKAGE.rglob("*.py")
            for name in re.findall(r"\bVBAO_[A-Z_]+\b", path.read_text())}


def test_every_variable_the_package_reads_is_a_checked_setting():
    assert read_variables() == set(settings.SETTINGS)
    assert {"VBAO_SELF_TEST_SECONDS", "VBAO_BUILD_SECONDS", "VBAO_KERNEL_SECONDS",
            "VBAO_SCHEDULER_TIMEOUT", "VBAO_UNWRAP_SECONDS",
            "VBAO_DEVICE"} <= set(settings.SETTINGS)


def test_the_accepted_seconds_fit_every_timer_vbao_hands_them_to():
    """The largest accepted bound, added to the monotonic clock, still fits threading's and
    select's timeouts (poll takes whole milliseconds in a C int) and a time_t."""
    assert 0 < settings.MAX_SECONDS <= threading.TIMEOUT_MAX
    assert settings.MAX_SECONDS * 1000 < 2**31
    assert settings.MAX_SECONDS < 2**31 - 2**30    # a 32-bit time_t lasts past now + the bound


SECONDS = [name for name, setting in settings.SETTINGS.items() if setting.seconds]
COMMANDS = sorted(next(action for action in build_parser()._actions
                       if isinstance(action, argparse._SubParsersAction)).choices)


@pytest.mark.parametrize("variable", SECONDS)
@pytest.mark.parametrize("bad", BAD_SECONDS)
def test_a_bad_bound_is_one_line_naming_it_and_its_range_on_every_command(variable, bad,
                                                                          monkeypatch, capsys,
                                                                          tmp_path):
    """Every command, each named bare (before its own arguments are read), and --version."""
    monkeypatch.setenv(variable, bad)
    expected = (f"vbao: error: {variable}={bad!r}: expected a number of seconds greater than 0 "
                f"and at most {settings.MAX_SECONDS:.0f}\n")
    out = tmp_path / "out.ply"
    for argv in (["--version"], ["ao", "missing.ply", str(out)],
                 *([command] for command in COMMANDS)):
        assert cli.main(argv) == 2
        captured = capsys.readouterr()
        assert (captured.out, captured.err) == ("", expected)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("variable", SECONDS)
@pytest.mark.parametrize("good", ["2.5", "1e-3", " 7 ", "1e6"])
def test_a_good_bound_is_read_as_its_number(variable, good, monkeypatch):
    monkeypatch.setenv(variable, good)
    settings.check_environment()
    assert settings.seconds(variable) == float(good)


@pytest.mark.parametrize("variable", SECONDS)
@pytest.mark.parametrize("unset", [None, ""])
def test_an_unset_or_empty_bound_is_its_default(variable, unset, monkeypatch):
    if unset is None:
        monkeypatch.delenv(variable, raising=False)
    else:
        monkeypatch.setenv(variable, unset)
    assert settings.seconds(variable) == settings.SETTINGS[variable].default


@pytest.mark.parametrize("bad", ["abc", "1e10"])
def test_the_version_with_a_bad_bound_is_one_line_not_a_traceback(bad):
    """As a user runs it: `VBAO_SELF_TEST_SECONDS=abc vbao --version` printed a traceback of
    41 lines, and 1e10 an OverflowError."""
    run = subprocess.run([sys.executable, "-m", "vbao_mesh", "--version"], capture_output=True,
                         text=True, env={**os.environ, "VBAO_SELF_TEST_SECONDS": bad})
    assert (run.returncode, run.stdout) == (2, "")
    assert run.stderr.startswith(f"vbao: error: VBAO_SELF_TEST_SECONDS={bad!r}: ")
    assert len(run.stderr.splitlines()) == 1


def test_a_device_name_is_any_text_and_empty_means_the_default(monkeypatch):
    monkeypatch.setenv("VBAO_DEVICE", "")
    settings.check_environment()
    assert settings.text("VBAO_DEVICE") is None
    monkeypatch.setenv("VBAO_DEVICE", "pocl 3.1")
    assert settings.text("VBAO_DEVICE") == "pocl 3.1"


def test_the_command_reference_lists_every_setting_with_its_default():
    """docs/cli.md's table of the environment: every setting, its default, nothing else."""
    text = (Path(__file__).parents[1] / "docs" / "cli.md").read_text()
    table = text[text.index("## Environment"):text.index("## The other commands")]
    rows = {match.group(1): match.group(2).strip() for match in
            re.finditer(r"^\| `(VBAO_\w+)` \|.*\| ([^|]+) \|$", table, re.M)}
    assert set(rows) == set(settings.SETTINGS)
    for name, setting in settings.SETTINGS.items():
        if setting.seconds:
            assert rows[name] == f"{setting.default:g}"
    assert f"above {settings.MAX_SECONDS:.0f} seconds" in table
