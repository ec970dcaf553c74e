"""MeshLab's renamings since 1.3.3: old filter and parameter names of a script -> today's.

The table (history/meshlab-history.json) was read off MeshLab's own sources at each release by
.ci/meshlab_history.py; docs/mlx.md says how. An entry, under the old display name:
`name`/`python` today's display and pymeshlab names (none for a filter with no successor),
`renamed` old parameter -> today's, `enums` old parameter -> {old index: today's index, or null
for a choice that is gone} of a renamed enum whose choices moved, `dropped` old parameter -> {type, default (as a script writes
it, or null where MeshLab computed it), harmless (only tuned speed or memory)}, `fixed`
parameters the successor needs to do what the old filter did, `meshset` the pymeshlab MeshSet
method that does the step, `noop` why the step does nothing today, `choose_by` the old parameter
whose value picks today's filter among `choices` (value -> display name).
"""
from __future__ import annotations

import functools
import json
import keyword
import re
from dataclasses import dataclass, field
from pathlib import Path

TABLE = Path(__file__).with_name("history") / "meshlab-history.json"


@dataclass(frozen=True)
class Legacy:
    """What an old filter name of a script stands for today."""

    old: str
    name: str | None
    python: str | None
    releases: str
    renamed: dict[str, str] = field(default_factory=dict)
    enums: dict[str, dict[str, str | None]] = field(default_factory=dict)
    dropped: dict[str, dict] = field(default_factory=dict)
    fixed: dict[str, str] = field(default_factory=dict)
    meshset: str | None = None
    noop: str | None = None
    choose_by: str | None = None
    choices: dict[str, str] = field(default_factory=dict)


@functools.lru_cache(maxsize=None)
def _table() -> dict:
    return json.loads(TABLE.read_text())


def legacy_filter(name: str) -> Legacy | None:
    """The entry of an old display name whose filter or parameters changed; None for a name
    MeshLab never renamed (or never had)."""
    entry = _table()["filters"].get(name) or _table()["filters"].get(name.strip())
    if entry is None:
        return None
    return Legacy(old=name, name=entry["name"], python=entry["python"],
                  releases=entry["releases"], renamed=entry["renamed"], enums=entry["enums"],
                  dropped=entry["dropped"], fixed=entry.get("fixed", {}),
                  meshset=entry.get("meshset"), noop=entry.get("noop"),
                  choose_by=entry.get("choose_by"), choices=entry.get("choices", {}))


def today_filter_names() -> list[str]:
    """The display names of today's MeshLab filters (2025.07)."""
    return list(_table()["today"])


def today_python_name(name: str) -> str | None:
    """pymeshlab's method for a display name of today's MeshLab (2025.07), by its source."""
    known = _table()["today"].get(name)
    return known and known["python"]


def today_parameters(name: str) -> dict[str, str]:
    """Today's parameter names of a filter (by display name) -> their GUI labels."""
    known = _table()["today"].get(name)
    return known["params"] if known else {}


def today_choices(name: str, parameter: str) -> list[str] | None:
    """The choices of an enum parameter of today's filter `name`, in index order."""
    known = _table()["today"].get(name)
    return known["enums"].get(parameter) if known else None


def labelled(name: str, parameter: str) -> str | None:
    """Today's parameter of filter `name` whose GUI label, spaces left out, is `parameter`
    (scripts written by other tools name FreezeMatrix for the label "Freeze Matrix")."""
    squeezed = re.sub(r"\s+", "", parameter).lower()
    found = [p for p, label in today_parameters(name).items()
             if label and re.sub(r"\s+", "", label).lower() == squeezed]
    return found[0] if len(found) == 1 else None


def python_parameter_name(meshlab_name: str) -> str:
    """pymeshlab's keyword for a MeshLab parameter name (lower case, `lambda` -> `lambda_`)."""
    name = re.sub(r"[^a-z0-9]+", "_", meshlab_name.lower()).strip("_")
    return name + "_" if keyword.iskeyword(name) else name

