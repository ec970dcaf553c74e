"""The documentation cannot drift from the code (docs/developing.md, "Testing"):

- every ```python and ```sh block of README.md and docs/*.md runs, in a scratch folder that holds
  the meshes the examples name, unless a `<!-- not run: reason -->` line precedes it;
- the reference part of docs/cli.md is what `vbao_mesh.cli.reference` generates from the parsers;
- the tables of `compute` and `Result` in docs/api.md match the signature, fields and docstrings.

Shell lines of the form `.venv/bin/vbao ARGS [> FILE]` and `.venv/bin/python -m MODULE ARGS` run
in this process (the same entry points, without a start-up of a few seconds per line); any other
line runs in bash. A Python block runs with `__name__ == "__main__"`, as a script; one that
starts a Dask cluster runs as a script file in its own process, as a user runs it, and must
guard its work with `if __name__ == "__main__":` (spawned workers import it).
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import inspect
import io
import os
import re
import runpy
import shlex
import shutil
import subprocess
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import pytest

import vbao_mesh
from vbao_mesh.cli import reference
from vbao_mesh.cli.main import build_parser
from vbao_mesh.cli.main import main as vbao
from vbao_mesh.meshlab.filter_options import OPTIONS

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
DRAGON = ROOT / "vbao_mesh" / "data" / "dragon.ply"
NOT_RUN = re.compile(r"^<!-- not run: (?P<reason>.*?) -->$", re.M)
FENCE = re.compile(r"^(?P<indent> *)```(?P<language>[\w+-]*)\s*$")
SHELL = {"sh", "shell", "bash"}


@dataclass(frozen=True)
class Example:
    """A fenced block of a page: its language, code, first line and why it is not run."""
    page: Path
    line: int
    language: str
    code: str
    not_run: str | None

    @property
    def name(self) -> str:
        return f"{self.page.relative_to(ROOT)}:{self.line}"


def examples(page: Path) -> list[Example]:
    """Every fenced block of `page` (its indentation removed), with the reason of a
    `<!-- not run: reason -->` on the nearest non-blank line above it."""
    lines = page.read_text(encoding="utf-8").split("\n")
    found, number = [], 0
    while number < len(lines):
        fence = FENCE.match(lines[number])
        if not fence:
            number += 1
            continue
        indent, end = len(fence["indent"]), number + 1
        while not lines[end].startswith(fence["indent"] + "```"):
            end += 1
        above = [line for line in lines[:number] if line.strip()]
        marker = NOT_RUN.match(above[-1].strip()) if above else None
        found.append(Example(page, number + 1, fence["language"],
                             "\n".join(line[indent:] for line in lines[number + 1:end]) + "\n",
                             marker["reason"] if marker else None))
        number = end + 1
    return found


EXAMPLES = [example for page in PAGES for example in examples(page)
            if example.language == "python" or example.language in SHELL]
RUN = [example for example in EXAMPLES if example.not_run is None]


@pytest.fixture
def workspace(tmp_path, monkeypatch) -> Path:
    """The folder an example runs in: dragon.ply, vbao_mesh/data/dragon.ply, filters/,
    scans/ (two copies of the dragon), docs/ with the pages (no pictures), .venv -> this
    environment."""
    shutil.copy(DRAGON, tmp_path / "dragon.ply")
    (tmp_path / "vbao_mesh" / "data").mkdir(parents=True)
    shutil.copy(DRAGON, tmp_path / "vbao_mesh" / "data" / "dragon.ply")
    shutil.copytree(ROOT / "filters", tmp_path / "filters")
    (tmp_path / "scans").mkdir()
    for name in ("dragon.ply", "wyvern.ply"):
        shutil.copy(DRAGON, tmp_path / "scans" / name)
    (tmp_path / "docs").mkdir()
    for page in (ROOT / "docs").glob("*.md"):
        shutil.copy(page, tmp_path / "docs" / page.name)
    (tmp_path / ".venv").symlink_to(sys.prefix)
    monkeypatch.chdir(tmp_path)
    return tmp_path


def shell_lines(code: str) -> list[str]:
    """The commands of a shell block, continuation lines joined, comments left out."""
    return [line for line in code.replace("\\\n", " ").split("\n")
            if line.strip() and not line.lstrip().startswith("#")]


def run_in_process(words: list[str], stdout: Path | None) -> int:
    """`.venv/bin/vbao ...` or `.venv/bin/python -m MODULE ...` in this process; its exit code."""
    with contextlib.ExitStack() as stack:
        if stdout is not None:
            stream = stack.enter_context(open(stdout, "wb"))
            stack.enter_context(contextlib.redirect_stdout(
                io.TextIOWrapper(stream, write_through=True)))
        if words[0] == ".venv/bin/vbao":
            return vbao(words[1:])
        stack.enter_context(pytest.MonkeyPatch.context()).setattr(sys, "argv", words[2:])
        stack.enter_context(warnings.catch_warnings())
        warnings.filterwarnings("ignore", "'.*' found in sys.modules", RuntimeWarning)  # imported
        try:
            runpy.run_module(words[2], run_name="__main__")
        except SystemExit as done:
            return done.code or 0
        return 0


def run_shell_line(line: str) -> None:
    words = shlex.split(line)
    stdout = None
    if len(words) > 2 and words[-2] == ">":
        stdout, words = Path(words[-1]), words[:-2]
    in_process = (words[0] == ".venv/bin/vbao" or words[:2] == [".venv/bin/python", "-m"])
    if in_process and not set(line) & set("|;&$`<*?") and line.count(">") <= 1:
        assert run_in_process(words, stdout) == 0, line
        return
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    done = subprocess.run(["bash", "-euo", "pipefail", "-c", line], env=env,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, f"{line}\n{done.stderr}"


def starts_a_cluster(code: str) -> bool:
    return "LocalCluster" in code or "Client(" in code


@pytest.mark.parametrize("example", RUN, ids=[example.name for example in RUN])
def test_every_example_runs(example, workspace):
    if example.language in SHELL:
        for line in shell_lines(example.code):
            run_shell_line(line)
    elif starts_a_cluster(example.code):
        assert 'if __name__ == "__main__":' in example.code, "spawned workers import the script"
        # the script's folder leads sys.path: not the workspace, whose vbao_mesh/data folder
        # would be taken for the package where it is installed editable
        script = workspace / "examples" / "example.py"
        script.parent.mkdir()
        script.write_text(example.code)
        done = subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                              timeout=300)
        assert done.returncode == 0, done.stderr
    else:
        exec(compile(example.code, example.name, "exec"), {"__name__": "__main__"})


def test_the_examples_are_found_and_the_few_not_run_say_why():
    assert len(RUN) >= 15
    assert {example.page.name for example in RUN} >= {"README.md", "api.md", "pymeshlab.md",
                                                     "cli.md", "applications.md", "pictures.md"}
    for example in EXAMPLES:
        assert example.not_run is None or example.not_run.strip(), f"{example.name}: no reason"
    markers = sum(len(NOT_RUN.findall(page.read_text(encoding="utf-8"))) for page in PAGES)
    assert markers == len(EXAMPLES) - len(RUN), "a not-run marker that precedes no example"


@pytest.mark.parametrize("page", PAGES, ids=[page.name for page in PAGES])
def test_no_example_hides_in_an_indented_block(page):
    """A shell command indented by four spaces, outside a fence, would be a code block that no
    test runs."""
    fenced = set()
    for example in examples(page):
        fenced.update(range(example.line, example.line + example.code.count("\n") + 1))
    loose = [number for number, line in enumerate(page.read_text(encoding="utf-8").split("\n"), 1)
             if re.match(r"    +(\.venv/bin/|bash |vbao |python )", line) and number not in fenced]
    assert loose == [], f"{page.name}: unfenced commands on lines {loose}"


def test_the_readme_keeps_the_two_commands():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "bash .ci/setup && .venv/bin/vbao demo\n" in text
    assert "bash .ci/setup && .venv/bin/pytest -q tests\n" in text
    assert len(text.split("\n")) <= 250


def test_the_cli_reference_is_what_the_parsers_generate():
    text = (ROOT / "docs" / "cli.md").read_text(encoding="utf-8")
    assert reference.updated(text) == text, (
        "docs/cli.md differs from the parsers: run "
        ".venv/bin/python -m vbao_mesh.cli.reference docs/cli.md")


def test_the_cli_reference_lists_every_subcommand_and_option():
    commands = reference.subcommands(build_parser())
    assert {"ao", "batch", "script", "views", "clean", "render"} <= set(commands)
    for name, (_, parser) in commands.items():
        text = "\n".join(reference.section(name, "a summary", parser))
        for action in parser._actions:
            if action.help == argparse.SUPPRESS:
                continue  # an option kept only to be refused with a reason (views' --clip)
            for option in set(action.option_strings) - {"-h", "--help"}:
                assert f"`{option}" in text or f", {option}" in text, (name, option)


def table(page: str, heading: str, header: int = 2) -> list[list[str]]:
    """The cells of the first table from the line `heading` on in docs/`page`, its first
    `header` rows (a heading line's none, a table's header and rule) left out."""
    text = (ROOT / "docs" / page).read_text(encoding="utf-8")
    section = text.split(f"\n{heading}\n", 1)[1]
    rows = []
    for line in section.split("\n"):
        if line.startswith("|"):
            rows.append([cell.strip() for cell in re.split(r"(?<!\\)\|", line.strip()[1:-1])])
        elif rows:
            break
    return rows[header:]


def words_of(docstring: str | None) -> set[str]:
    return set(re.findall(r"\w+", docstring or ""))


def test_the_compute_table_is_the_signature_and_its_docstring():
    rows = table("api.md", "## compute")
    parameters = inspect.signature(vbao_mesh.compute).parameters.values()
    assert [row[0].strip("`") for row in rows] == [p.name for p in parameters]
    for row, parameter in zip(rows, parameters):
        default = "" if parameter.default is inspect.Parameter.empty else f"`{parameter.default!r}`"
        assert row[1] == default, parameter.name
        assert parameter.name in words_of(vbao_mesh.compute.__doc__), parameter.name


def public_members(cls: type) -> dict[str, object]:
    """Fields, properties and methods of `cls` that do not start with _."""
    members = {field.name: field for field in dataclasses.fields(cls)}
    members.update({name: value for name, value in vars(cls).items() if not name.startswith("_")
                    and (inspect.isfunction(value) or isinstance(value, property))})
    return members


def call_form(name: str, function) -> str:
    """name(a, b=1) as api.md writes a method."""
    parameters = list(inspect.signature(function).parameters.values())[1:]
    return f"{name}(" + ", ".join(
        p.name if p.default is inspect.Parameter.empty else f"{p.name}={p.default!r}"
        for p in parameters) + ")"


def test_the_result_table_is_the_result_and_its_docstrings():
    rows = {row[0].strip("`").split("(")[0]: row[0].strip("`")
            for row in table("api.md", "## Result")}
    members = public_members(vbao_mesh.Result)
    assert set(rows) == set(members)
    for name, member in members.items():
        if isinstance(member, dataclasses.Field):
            assert name in words_of(vbao_mesh.Result.__doc__), f"Result's docstring: {name}"
        elif inspect.isfunction(member):
            assert rows[name] == call_form(name, member)
            assert inspect.getdoc(member), name
        else:
            assert member.__doc__, name


def test_the_filter_page_lists_every_option_of_the_filter():
    """docs/pymeshlab.md's table names every option (and the old `colorize`), and its example
    calls the filter with all of them, as it says."""
    options = [option.name for option in OPTIONS]
    named = {name for row in table("pymeshlab.md", "| option | meaning |", header=1)
             for name in re.findall(r"`(\w+)`", row[0])}
    assert named == {*options, "colorize"}
    example = next(example.code for example in examples(ROOT / "docs" / "pymeshlab.md")
                   if example.language == "python")
    call = example.split("compute_scalar_by_viewpoint_ambient_occlusion(", 1)[1].split(")\n", 1)[0]
    assert re.findall(r"(\w+)=", call) == options
