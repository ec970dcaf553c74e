"""Mutation testing of one module with mutmut 2's mutation operators and a plain driver: each
mutant is written over the module, the given pytest command runs, the module is restored.

    python .ci/mutants.py MODULE.py [PYTEST ARGS...]     (run in a scratch copy of the tree)

mutmut's own runner shares an SQLite cache between two processes and loses it under load;
this driver keeps one JSON line per mutant in .mutants-<module>.jsonl instead, and a rerun
skips the mutants already killed of the same module source (survivors are tried again).
Prints the score and each surviving mutant's changed line.
"""
from __future__ import annotations

import hashlib
import json
import subprocess
import sys
import time
from pathlib import Path

from mutmut import Context, list_mutations, mutate

from mutation_log import decided

# hypothesis's pytest plugin takes half of a small test run's start (3 s of 6); the modules'
# test files in .ci/mutate do not use hypothesis
NO_HYPOTHESIS = ("-p", "no:hypothesispytest")


def run_tests(pytest_args: list[str], timeout: float) -> str:
    """'killed', 'survived' or 'timeout' for the tests against the module as it is on disk."""
    try:
        done = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider",
                               "-n", "0", *NO_HYPOTHESIS, *pytest_args], capture_output=True,
                              timeout=timeout)
    except subprocess.TimeoutExpired:
        return "timeout"
    return "survived" if done.returncode == 0 else "killed"


def changed_line(original: str, mutated: str) -> str:
    for before, after in zip(original.splitlines(), mutated.splitlines()):
        if before != after:
            return f"{before.strip()}  ->  {after.strip()}"
    return "(a line removed)"


def main(module: str, pytest_args: list[str]) -> int:
    path = Path(module)
    source = path.read_text()
    digest = hashlib.sha256(source.encode()).hexdigest()
    log = Path(f".mutants-{path.stem}.jsonl")
    done = decided(log, digest)
    start = time.monotonic()
    if run_tests(pytest_args, timeout=1800) != "survived":
        print(f"{module}: the tests fail without any mutation", file=sys.stderr)
        return 2
    timeout = max(60.0, 10 * (time.monotonic() - start))
    ids = list_mutations(Context(source=source, filename=module))
    with log.open("a") as out:
        for number, mutation_id in enumerate(ids):
            key = f"{mutation_id.line_number}:{mutation_id.index}"
            if done.get(key, {}).get("status") in ("killed", "timeout"):
                continue
            mutated, _ = mutate(Context(source=source, filename=module, mutation_id=mutation_id))
            try:
                path.write_text(mutated)
                status = run_tests(pytest_args, timeout)
            finally:
                path.write_text(source)
            done[key] = dict(id=key, source=digest, status=status,
                             change=changed_line(source, mutated))
            out.write(json.dumps(done[key]) + "\n")
            out.flush()
    statuses = [done[f"{m.line_number}:{m.index}"]["status"] for m in ids]
    killed = sum(s in ("killed", "timeout") for s in statuses)
    print(f"{module}: {killed}/{len(ids)} killed ({100 * killed / max(len(ids), 1):.1f} %), "
          f"{statuses.count('timeout')} of them by a timeout")
    for m in ids:
        record = done[f"{m.line_number}:{m.index}"]
        if record["status"] == "survived":
            print(f"  survived line {m.line_number}: {record['change']}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2:]))
