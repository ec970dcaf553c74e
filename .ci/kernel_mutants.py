"""Mutation testing of the OpenCL kernels (kernels/*.cl), which mutmut cannot reach.

    python .ci/kernel_mutants.py [--sample N] [--seed S] [--stage NAME ...] [--list]

Run by .ci/mutate-kernels in a scratch copy of the tree. Each mutant is one operator change in
one kernel function (its stage): a comparison, arithmetic, bit or logical operator turned, an
integer constant +1 or -1, SMALLER/LARGER or min/max swapped, or a statement dropped. Per mutant:
  1. the mutated kernels are built and vbao's own known-answer self-test run on them
     (engine/selftest.py): "did not compile" ends it; whether the self-test caught it is noted;
  2. the kernel's fast exactness tests run with the self-test passing everything (a pytest
     plugin of the harness), so that what kills a mutant is a test: "killed" (a test failed or
     timed out) or "survived". VBAO_HYPOTHESIS_EXAMPLES (default 100 here) sets the examples
     of the hypothesis tests among them.
Survivors listed as equivalent in docs/mutation.md ("- `ID` reason") count as "equivalent".
One JSON line per mutant goes to .kernel-mutants.jsonl (a rerun skips mutants already decided
for the same kernel source), then the score per stage is printed.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import random
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from mutation_log import decided

KERNELS = ("coverage.cl", "channel.cl", "visibility.cl", "texels.cl")
TESTS = {  # the fast exactness tests of each kernel file
    "coverage.cl": ["tests/test_coverage.py", "tests/test_subpixel.py", "tests/test_streaming.py",
                    "tests/test_properties.py::test_kernel_counts_equal_the_slow_reference_on_random_small_meshes"],
    "channel.cl": ["tests/test_channel.py", "tests/test_streaming.py"],
    "visibility.cl": ["tests/test_visibility.py", "tests/test_streaming.py"],
    "texels.cl": ["tests/test_texels.py", "tests/test_texel_visibility.py"],
}
TOKEN = re.compile(r"""
    (?P<comment>//[^\n]*|/\*.*?\*/)
  | (?P<preprocessor>^[ \t]*\#[^\n]*(?:\\\n[^\n]*)*)
  | (?P<number>0[xX][0-9a-fA-F]+[uUlL]*|\d+\.\d*(?:[eE][-+]?\d+)?[fF]?|\d+[eE][-+]?\d+[fF]?
                |\d+[uUlL]*)
  | (?P<name>[A-Za-z_]\w*)
  | (?P<operator><<=|>>=|->|\+\+|--|<<|>>|<=|>=|==|!=|&&|\|\||\+=|-=|\*=|/=|%=|&=|\|=|\^=
                  |[-+*/%<>=!&|^~?:;,.(){}\[\]])
  | (?P<space>\s+)
""", re.X | re.S | re.M)
REPLACEMENTS = {
    "<": ["<=", ">"], "<=": ["<", ">"], ">": [">=", "<"], ">=": [">", "<"],
    "==": ["!="], "!=": ["=="],
    "+": ["-"], "-": ["+"], "*": ["/"], "/": ["*"], "%": ["/"],
    "&": ["|"], "|": ["&"], "^": ["|"], "<<": [">>"], ">>": ["<<"], "~": [""],
    "&&": ["||"], "||": ["&&"], "!": [""],
    "+=": ["-="], "-=": ["+="], "|=": ["&="], "&=": ["|="], "++": ["--"], "--": ["++"],
    "SMALLER": ["LARGER"], "LARGER": ["SMALLER"], "min": ["max"], "max": ["min"],
}
FUNCTION = re.compile(r"(?:__kernel\s+void|INLINE\s+[\w ]+?|static\s+inline\s+[\w ]+?)\s+"
                      r"(\w+)\s*\(", re.S)
DECLARATION = re.compile(r"(?:(?:__\w+|const)\s+)*[A-Za-z_]\w*(?:\s+const)?\s+\**\s*[A-Za-z_]\w*\s*[=;\[,]")
KEYWORD = re.compile(r"(?:const|return|if|for|while|else|typedef|break|continue)\b")


@dataclass(frozen=True)
class Mutant:
    """`original` at characters start..end of kernel `file` (line, column from 0), in the
    function `stage`, turned into `replacement`."""

    file: str
    stage: str
    line: int
    column: int
    start: int
    end: int
    original: str
    replacement: str

    @property
    def id(self) -> str:
        return f"{self.file}:{self.line}:{self.column} {self.original!r} -> {self.replacement!r}"

    def applied(self, source: str) -> str:
        return source[:self.start] + self.replacement + source[self.end:]


def function_spans(source: str) -> list[tuple[str, int, int]]:
    """(name, body start, body end) of each function defined in the source."""
    spans = []
    for found in FUNCTION.finditer(source):
        if source[source.rfind("\n", 0, found.start()) + 1:found.start()].lstrip().startswith("#"):
            continue                         # a macro such as INLINE's definition
        body = source.find("{", found.end())
        semicolon = source.find(";", found.end())
        if body < 0 or 0 <= semicolon < body:
            continue                         # a declaration, or a macro's text
        depth, position = 0, body
        while True:
            depth += (source[position] == "{") - (source[position] == "}")
            position += 1
            if depth == 0:
                break
        spans.append((found.group(1), body, position))
    return spans


def statements(source: str, start: int, end: int) -> list[tuple[int, int]]:
    """(first, last) character spans of the statements ending in ';' in source[start:end] that
    begin after '{', '}' or ';' (not the parts of a for (...;...;...) header)."""
    spans, begin, depth = [], None, 0
    for token in TOKEN.finditer(source, start, end):
        kind, text = token.lastgroup, token.group()
        if kind in ("space", "comment", "preprocessor"):
            continue
        if depth == 0 and text in "{};":
            if text == ";" and begin is not None:
                spans.append((begin, token.end()))
            begin = None
            continue
        depth += (text == "(") - (text == ")")
        if begin is None:
            begin = token.start()
    return spans


def mutants_of(name: str, source: str) -> list[Mutant]:
    """Every mutant of one kernel file, in order."""
    found = []
    for stage, start, end in function_spans(source):
        for token in TOKEN.finditer(source, start, end):
            kind, text = token.lastgroup, token.group()
            if kind == "number" and re.fullmatch(r"\d+[uUlL]*|0[xX][0-9a-fA-F]+[uUlL]*", text):
                digits = re.match(r"0[xX][0-9a-fA-F]+|\d+", text).group()
                suffix = text[len(digits):]
                value = int(digits, 0)
                options = [str(value + 1) + suffix] + ([str(value - 1) + suffix] if value else [])
            elif kind in ("operator", "name"):
                options = REPLACEMENTS.get(text, [])
            else:
                options = []
            for replacement in options:
                found.append(_mutant(name, source, stage, token.start(), token.end(), text,
                                     replacement))
        for first, last in statements(source, start, end):
            text = source[first:last]
            if not KEYWORD.match(text) and not DECLARATION.match(text):
                found.append(_mutant(name, source, stage, first, last, text, ""))
    return found


def _mutant(name, source, stage, start, end, original, replacement) -> Mutant:
    return Mutant(name, stage, source.count("\n", 0, start) + 1,
                  start - source.rfind("\n", 0, start) - 1, start, end, original, replacement)


def equivalents(docs: Path) -> dict[str, str]:
    """Mutant id -> reason, from the lines "- `ID` reason" of docs/mutation.md."""
    if not docs.is_file():
        return {}
    return {match.group(1): match.group(2).strip()
            for match in re.finditer(r"^- `([^`]+\.cl:\d+:\d+ [^`]+)` (.+)$", docs.read_text(),
                                     re.M)}


SELF_TEST = """
import sys
from vbao_mesh.engine import opencl, probe
try:
    found = probe.checked(opencl.candidates(sys.argv[1])[0])
except Exception as error:
    print("crashed", type(error).__name__); sys.exit(0)
print("compile" if found.failure and "cannot build" in found.failure or
      found.failure and "without its kernels" in found.failure else
      "caught" if found.failure else "passed")
"""


def self_test(device: str, env: dict) -> str:
    """'compile' (did not build), 'caught' (the self-test refused it), 'passed' or 'crashed'."""
    try:
        done = subprocess.run([sys.executable, "-c", SELF_TEST, device], capture_output=True,
                              text=True, env=env, timeout=180)
    except subprocess.TimeoutExpired:
        return "caught"      # a kernel that never finishes is refused as surely
    words = done.stdout.split()
    return words[0] if done.returncode == 0 and words else "crashed"


def run_tests(files: list[str], select: str, env: dict, timeout: float) -> str:
    try:
        done = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                               "-n", "0", "-p", "_vbao_no_self_test", *files, "-k", select],
                              capture_output=True, env=env, timeout=timeout)
    except subprocess.TimeoutExpired:
        return "killed"
    return "survived" if done.returncode == 0 else "killed"


NO_SELF_TEST = '''"""A pytest plugin of the harness: every device passes its probe, which runs no self-test
(and keeps no outcome), so that tests alone kill."""


def pytest_configure(config):
    from vbao_mesh.engine import probe
    probe.probed = lambda device, sources: (probe.Outcome(True, None), False)
'''


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sample", type=int, default=0,
                        help="a random sample of N mutants (0: all)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--stage", nargs="*", default=[], help="only these kernel functions")
    parser.add_argument("--list", action="store_true", help="list the mutants and stop")
    args = parser.parse_args()
    root = Path.cwd()
    sources = {name: (root / "kernels" / name).read_text() for name in KERNELS}
    everything = [m for name in KERNELS for m in mutants_of(name, sources[name])
                  if not args.stage or m.stage in args.stage]
    if args.list:
        for mutant in everything:
            print(mutant.stage, mutant.id)
        print(f"{len(everything)} mutants")
        return 0
    chosen = (sorted(random.Random(args.seed).sample(everything, args.sample),
                     key=everything.index) if args.sample else everything)
    from vbao_mesh.engine.opencl import all_devices, device_name, platform_version
    device = all_devices()[0]
    env = dict(os.environ, PYTHONPATH=str(root), VBAO_DEVICE=device_name(device),
               POCL_CACHE_DIR=str(root / ".pocl-mutants"))
    env.setdefault("VBAO_HYPOTHESIS_EXAMPLES", "100")
    platform_id = platform_version(device.platform).lower().replace(" ", "-")
    select = f"not pocl or {platform_id}"   # the exactness tests on one platform
    digest = hashlib.sha256("".join(sources.values()).encode()).hexdigest()
    log = root / ".kernel-mutants.jsonl"
    done = decided(log, digest)
    (root / "_vbao_no_self_test.py").write_text(NO_SELF_TEST)
    start = time.monotonic()
    for name in KERNELS:
        if run_tests(TESTS[name], select, env, 3600) != "survived":
            print(f"{name}: the tests fail without any mutation", file=sys.stderr)
            return 2
    timeout = max(120.0, 5 * (time.monotonic() - start) / len(KERNELS))
    with log.open("a") as out:
        for number, mutant in enumerate(chosen, 1):
            if mutant.id in done:
                continue
            path = root / "kernels" / mutant.file
            try:
                path.write_text(mutant.applied(sources[mutant.file]))
                caught = self_test(device_name(device), env)
                status = ("did not compile" if caught == "compile" else
                          run_tests(TESTS[mutant.file], select, env, timeout))
            finally:
                path.write_text(sources[mutant.file])
            done[mutant.id] = dict(id=mutant.id, source=digest, stage=mutant.stage,
                                   status=status, self_test=caught)
            out.write(json.dumps(done[mutant.id]) + "\n")
            out.flush()
            print(f"[{number}/{len(chosen)}] {status:15} self-test {caught:8} {mutant.stage}: "
                  f"{mutant.id}", flush=True)
    report(chosen, done, equivalents(root / "docs" / "mutation.md"), len(everything))
    return 0


def report(chosen: list[Mutant], done: dict, equivalent: dict[str, str], total: int) -> None:
    """The score per stage: killed / (all that compiled - equivalent)."""
    print(f"\n{len(chosen)} of {total} mutants" + (" (a random sample)" if len(chosen) < total
                                                  else ""))
    print(f"{'stage':22} {'killed':>7} {'survived':>9} {'equiv.':>7} {'no build':>9} "
          f"{'score':>7} {'self-test':>10}")
    stages = sorted({m.stage for m in chosen}, key=lambda s: [m.stage for m in chosen].index(s))
    for stage in stages + ["all"]:
        records = [done[m.id] for m in chosen if stage in ("all", m.stage) and m.id in done]
        counts = {key: sum(r["status"] == key for r in records)
                  for key in ("killed", "survived", "did not compile")}
        equal = sum(r["status"] == "survived" and r["id"] in equivalent for r in records)
        alive = counts["survived"] - equal
        scored = counts["killed"] + alive
        caught = sum(r["self_test"] == "caught" for r in records)
        score = f"{100 * counts['killed'] / scored:.0f} %" if scored else "-"
        print(f"{stage:22} {counts['killed']:7} {alive:9} {equal:7} "
              f"{counts['did not compile']:9} {score:>7} {caught:10}")
    for record in done.values():
        if record["status"] == "survived" and record["id"] not in equivalent and \
                record["id"] in {m.id for m in chosen}:
            print(f"  survived: {record['stage']}: {record['id']}")


if __name__ == "__main__":
    sys.exit(main())
