"""The JSONL logs of the mutation harnesses (.ci/mutants.py, .ci/kernel_mutants.py): one record
per decided mutant, kept across reruns of the same source."""
from __future__ import annotations

import json
from pathlib import Path


def decided(log: Path, digest: str) -> dict[str, dict]:
    """The records of a JSONL mutation log whose "source" is `digest`, by mutant id: the
    mutants a rerun on the same source skips."""
    if not log.exists():
        return {}
    records = (json.loads(line) for line in log.read_text().splitlines())
    return {record["id"]: record for record in records if record["source"] == digest}
