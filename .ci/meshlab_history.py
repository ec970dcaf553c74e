"""Build vbao_mesh/meshlab/history/meshlab-history.json from MeshLab's own git history.

Usage:
    python .ci/meshlab_history.py MESHLAB_GIT_DIR > vbao_mesh/meshlab/history/meshlab-history.json
    python .ci/meshlab_history.py --check MESHLAB_GIT_DIR   (with vbao_mesh importable)

--check writes, for every release, a one-step script of each filter with the parameters whose
defaults are plain literals (and its mesh parameters naming mesh 0), and counts how many `vbao script` accepts, refuses because the filter
reads or writes files, finds no successor for, or refuses for another reason (listed).

MESHLAB_GIT_DIR is a clone (or bare git directory) of github.com/cnr-isti-vclab/meshlab with its
release tags. For every release in RELEASES it reads, with `git show`, each filter plugin's
C++ sources (filterName(), pythonFilterName(), initParameterList()/initParameterSet()) and the
XML-described filters of MeshLab <= 2020 (<FILTER filterName=...><PARAM parName=...>). A filter
is the same filter across releases when its plugin folder and its ID (FP_...) are the same; an
old parameter is the same as today's when its name (case aside) or else its GUI label and type
are the same. The successors of removed filters (SUCCESSORS) are the one hand-written part.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
import xml.etree.ElementTree as ElementTree

# MeshLab 1.3.x had no release tags in this repository: its names are read at two commits of
# master (the 1.3.3 release notes of April 2014, and mid-2016, just before 2016.12's renaming).
RELEASES = ["5eb859bc7578af1b2a093ece379156fbe6538056", "43d3ea8adb8a5f3d055a9fac6cb7ce29bd2e7ec0",
            "v2016.12", "Meshlab-2020.02", "Meshlab-2020.03", "Meshlab-2020.04", "Meshlab-2020.05",
            "Meshlab-2020.06", "Meshlab-2020.07", "Meshlab-2020.09", "Meshlab-2020.12",
            "Meshlab-2021.05", "Meshlab-2021.07", "Meshlab-2021.10", "MeshLab-2022.02",
            "MeshLab-2023.12"]
LABELS = {RELEASES[0]: "1.3.3 (master 2014-04-08)", RELEASES[1]: "1.3.x (master 2016-05-23)"}
TODAY = "MeshLab-2025.07"  # the MeshLab that pymeshlab 2025.7 is built from

# XML-described filters of MeshLab <= 2020 -> (plugin folder, ID) of the C++ filter of today that
# replaced them (same plugin, same parameters): read off the commits that ported them.
XML_PORTS = {"filter_screened_poisson": "filter_screened_poisson",
             "filter_measure": "filter_measure", "filter_voronoi": "filter_voronoi",
             "filter_mutualinfoxml": "filter_mutualinfo"}

# Filters whose ID changed or that left MeshLab, read off the commits that removed them:
# (plugin folder, old ID) -> what a script's step of it becomes today. "filter": (plugin, ID) of
# the successor, "fixed": parameters the successor needs to do what the old filter did,
# "renamed": old parameter -> successor's, "harmless": dropped parameters that only tuned speed
# or memory; "meshset": the pymeshlab MeshSet method that does it; "noop": why it does nothing;
# "choose_by": the old parameter whose value picks the successor among "choices".
SUCCESSORS = {
    ("filter_clean", "FP_REMOVE_NON_MANIF_EDGE"): {
        "filter": ("filter_clean", "FP_REPAIR_NON_MANIF_EDGE"), "fixed": {"method": "0"}},
    ("filter_clean", "FP_REMOVE_NON_MANIF_EDGE_SPLIT"): {
        "filter": ("filter_clean", "FP_REPAIR_NON_MANIF_EDGE"), "fixed": {"method": "1"}},
    ("filter_poisson", "FP_POISSON_RECON"): {
        "filter": ("filter_screened_poisson", "*"),
        "renamed": {"OctDepth": "depth", "SamplesPerNode": "samplesPerNode"},
        "harmless": ["SolverDivide"]},
    ("filter_clean", "FP_REMOVE_TVERTEX_COLLAPSE"): {
        "filter": ("filter_clean", "FP_REMOVE_TVERTEX"), "fixed": {"method": "0"}},
    ("filter_clean", "FP_REMOVE_TVERTEX_FLIP"): {
        "filter": ("filter_clean", "FP_REMOVE_TVERTEX"), "fixed": {"method": "1"}},
    ("filter_ao", "FP_VERT_AMBIENT_OCCLUSION"): {
        "filter": ("filter_ao", "FP_AMBIENT_OCCLUSION"), "fixed": {"occMode": "0"},
        "harmless": ["useVBO"]},
    ("filter_ao", "FP_FACE_AMBIENT_OCCLUSION"): {
        "filter": ("filter_ao", "FP_AMBIENT_OCCLUSION"), "fixed": {"occMode": "1"},
        "harmless": ["useVBO"]},
    ("filter_func", "FF_DEF_VERT_ATTRIB"): {"filter": ("filter_func", "FF_DEF_VERT_SCALAR_ATTRIB")},
    ("filter_func", "FF_DEF_FACE_ATTRIB"): {"filter": ("filter_func", "FF_DEF_FACE_SCALAR_ATTRIB")},
    # The voxel-based CSG (removed in 2021.05) -> the exact mesh booleans, one filter per
    # Operator value; its voxel size and marching-cubes options mean nothing to an exact result.
    ("filter_csg", "FP_CSG"): {
        "filter": ("filter_mesh_booleans", "MESH_INTERSECTION"), "choose_by": "Operator",
        "choices": {"0": ("filter_mesh_booleans", "MESH_INTERSECTION"),
                    "1": ("filter_mesh_booleans", "MESH_UNION"),
                    "2": ("filter_mesh_booleans", "MESH_DIFFERENCE")},
        "renamed": {"FirstMesh": "first_mesh", "SecondMesh": "second_mesh"},
        "harmless": ["Delta", "SubDelta", "Extended"]},
    ("filter_layer", "FP_SELECTCURRENT"): {"meshset": "set_current_mesh"},
    ("filter_clean", "FP_COMPACT_VERT"): {
        "noop": "pymeshlab keeps its meshes compact; MeshLab removed the filter in 2016.12"},
    ("filter_clean", "FP_COMPACT_FACE"): {
        "noop": "pymeshlab keeps its meshes compact; MeshLab removed the filter in 2016.12"},
}

# Parameters renamed in every filter that had them: b26d47f8d (2016-11, "Heavy refactoring of
# the matrix transformation filters") renamed ToAll to allLayers.
PARAMETER_RENAMES = {"ToAll": "allLayers"}

STRING = r'"((?:[^"\\]|\\.)*)"'


def git(repo: str, *args: str) -> str:
    return subprocess.run(["git", "--git-dir", repo, *args], check=True, capture_output=True,
                          text=True, errors="replace").stdout


def sources(repo: str, tag: str) -> dict[str, list[str]]:
    """Plugin folder -> paths of its .cpp and .xml files at `tag`."""
    plugins: dict[str, list[str]] = {}
    for path in git(repo, "ls-tree", "-r", "--name-only", tag, "src/meshlabplugins").split("\n"):
        parts = path.split("/")
        if len(parts) >= 4 and parts[2].startswith("filter_") and \
                path.endswith((".cpp", ".xml")):
            plugins.setdefault(parts[2], []).append(path)
    return plugins


def strip_comments(code: str) -> str:
    code = re.sub(r"/\*.*?\*/", " ", code, flags=re.DOTALL)
    return re.sub(r"//[^\n]*", " ", code)


def body(code: str, function: str) -> str | None:
    """The text between the braces of the definition of ::function(...)."""
    match = re.search(rf"::\s*{function}\s*\([^;{{]*\)\s*(const)?\s*{{", code)
    if not match:
        return None
    depth, start = 1, match.end()
    for i in range(start, len(code)):
        depth += {"{": 1, "}": -1}.get(code[i], 0)
        if depth == 0:
            return code[start:i]
    return None


def split_cases(text: str) -> list[tuple[list[str], str]]:
    """[(case labels, code)] of a switch body, labels that fall through sharing their code."""
    pieces = re.split(r"\bcase\s+([\w:]+)\s*:(?!:)", text)
    groups: list[tuple[list[str], str]] = []
    labels: list[str] = []
    for i in range(1, len(pieces), 2):
        label, code = pieces[i].split("::")[-1], pieces[i + 1]
        labels.append(label)
        if code.strip():
            groups.append((labels, code))
            labels = []
    return groups


def returned_strings(text: str | None) -> dict[str, str]:
    """ID -> the string a filterName()-like switch returns for it."""
    if text is None:
        return {}
    names = {}
    for labels, code in split_cases(text):
        found = re.search(r"return[^;]*?" + STRING, code)
        if found:
            for label in labels:
                names[label] = found.group(1)
    if not names:  # a plugin with one filter returns its name outright
        found = re.search(r"return[^;]*?" + STRING, text)
        if found:
            names["*"] = found.group(1)
    return names


def split_arguments(text: str) -> list[str]:
    """The top-level comma-separated arguments at the start of `text` (after the '(')."""
    args, depth, current, quoted = [], 0, [], False
    for i, ch in enumerate(text):
        if quoted:
            current.append(ch)
            if ch == '"' and text[i - 1] != "\\":
                quoted = False
            continue
        if ch == '"':
            quoted = True
        elif ch in "([{":
            depth += 1
        elif ch in ")]}":
            if depth == 0:
                args.append("".join(current).strip())
                return args
            depth -= 1
        elif ch == "," and depth == 0:
            args.append("".join(current).strip())
            current = []
            continue
        current.append(ch)
    return args


def literal(text: str) -> str | None:
    """A default written as a plain literal (number, bool, string), as a script writes it."""
    text = re.sub(r"^\(\w+\)\s*", "", text.strip())
    if re.fullmatch(r"[+-]?\d+(\.\d*)?([eE][+-]?\d+)?f?", text):
        return text.rstrip("f")
    if text in ("true", "false"):
        return text
    return None


def parameters(text: str | None) -> dict[str, list[dict]]:
    """ID -> [{name, type, default, label}] of an initParameterList()-like function."""
    if text is None:
        return {}
    groups = split_cases(text) or [(["*"], text)]
    found: dict[str, list[dict]] = {}
    for labels, code in groups:
        params = []
        for match in re.finditer(r"\b(Rich\w+)\s*\(\s*" + STRING, code):
            kind, name = match.group(1), match.group(2)
            if kind in ("RichParameterList", "RichParameterSet", "RichParameter"):
                continue
            args = split_arguments(code[match.end():].lstrip(", \t\n"))
            enum = kind == "RichEnum" and len(args) > 1
            strings = [re.search(STRING, a) for a in args[2 if enum else 0:]]
            label = next((s.group(1) for s in strings if s), "")
            params.append({"name": name, "type": kind,
                           "default": literal(args[0]) if args else None, "label": label,
                           "choices": choices(args[1], code, text) if enum else None})
        for label in labels:
            found.setdefault(label, []).extend(params)
    return found


def choices(arg: str, code: str, function: str) -> list[str] | None:
    """The choices of a RichEnum: written in its argument (QStringList() << "a" << "b", or
    {"a", "b"}), or put in the variable it names by `name << "a"`, `name.push_back("a")` or
    `name.append("a")` in the filter's case (else anywhere in the function); None where
    they cannot be read."""
    if '"' in arg:
        return re.findall(STRING, arg)
    variable = re.fullmatch(r"\w+", arg.strip())
    if not variable:
        return None
    name = re.escape(variable.group(0))
    pattern = (rf"\b{name}\s*(?:=\s*QStringList\(\)\s*)?((?:<<\s*(?:tr\()?\s*{STRING}\s*\)?\s*)+)"
               rf"|\b{name}\s*\.\s*(?:push_back|append)\s*\(\s*(?:tr\()?\s*{STRING}"
               rf"|\b{name}\s*=\s*(?:QStringList\s*)?{{([^}}]*)}}")
    for scope in (code, function):
        found = []
        for match in re.finditer(pattern, scope):
            found += re.findall(STRING, match.group(1) or match.group(4) or "") \
                or [match.group(3)]
        if found:
            return found
    return None


def xml_filters(text: str) -> dict[str, dict]:
    """Filter name -> {params} of a MeshLab <= 2020 XML filter description."""
    filters = {}
    for element in ElementTree.fromstring(text).iter("FILTER"):
        params = []
        for param in element.iter("PARAM"):
            gui = next((child.get("guiLabel", "") for child in param if child.get("guiLabel")), "")
            params.append({"name": param.get("parName"), "type": "xml:" + param.get("parType", ""),
                           "default": literal(param.get("parDefault", "")), "label": gui})
        filters[element.get("filterName")] = {"params": params}
    return filters


def release(repo: str, tag: str) -> dict[tuple[str, str], dict]:
    """(plugin folder, ID) -> {name, python, params} of every filter of a release."""
    filters = {}
    for plugin, paths in sources(repo, tag).items():
        names, pythons, params = {}, {}, {}
        for path in paths:
            try:
                code = git(repo, "show", f"{tag}:{path}")
            except subprocess.CalledProcessError:  # a blob the snapshot lacks (none so far)
                print(f"missing {tag}:{path}", file=sys.stderr)
                continue
            if path.endswith(".xml"):
                try:
                    for name, described in xml_filters(code).items():
                        filters[(plugin, "xml:" + name)] = {"name": name, "python": None,
                                                            **described}
                except ElementTree.ParseError:
                    pass
                continue
            code = strip_comments(code)
            names.update(returned_strings(body(code, "filterName")))
            pythons.update(returned_strings(body(code, "pythonFilterName")))
            for function in ("initParameterList", "initParameterSet"):
                for ident, plist in parameters(body(code, function)).items():
                    params.setdefault(ident, []).extend(plist)
        for ident, name in names.items():
            own = params.get(ident, params.get("*", [])) if len(names) == 1 or ident in params \
                else []
            filters[(plugin, ident)] = {"name": name, "python": pythons.get(ident),
                                        "params": own}
    return filters


def successor(old: dict, today: dict[tuple[str, str], dict], key: tuple[str, str]) -> dict | None:
    """Today's filter (with SUCCESSORS' additions) that does what filter `old`, found at
    (plugin folder, ID) `key` in an old release, did; None where none does."""
    hand = SUCCESSORS.get(key)
    if hand is not None:
        if "filter" not in hand:
            return {"name": None, "python": None, "params": [], **hand}
        plugin = hand["filter"][0]
        ported = [f for (p, i), f in today.items() if (p, i) == hand["filter"]
                  or (p == plugin and hand["filter"][1] == "*")]
        if len(ported) != 1:
            return None
        if "choices" in hand:  # value -> today's display name
            hand = {**hand, "choices": {value: today[choice]["name"]
                                        for value, choice in hand["choices"].items()}}
        return {**ported[0], **hand}
    if key in today:
        return today[key]
    plugin, ident = key
    if ident.startswith("xml:"):  # the ported filter of the same name, or the plugin's only one
        ported = [f for (p, i), f in today.items() if p == XML_PORTS.get(plugin)]
        same = [f for f in ported if f["name"].strip() == old["name"].strip()]
        return (same or ported)[0] if len(same) == 1 or len(ported) == 1 else None
    moved = [f for (p, i), f in today.items() if i == ident]
    return moved[0] if len(moved) == 1 else None


def same_choice(a: str, b: str) -> bool:
    return a.strip().lower() == b.strip().lower()


def enum_map(old: dict, new: dict) -> dict[str, str | None] | None:
    """Old index -> today's index (None: the choice is gone) of an enum whose choices moved."""
    if old.get("choices") is None or new.get("choices") is None or \
            [c.lower() for c in old["choices"]] == [c.lower() for c in new["choices"]]:
        return None
    return {str(i): next((str(j) for j, now in enumerate(new["choices"]) if same_choice(c, now)),
                         None) for i, c in enumerate(old["choices"])}


def parameter_map(old: list[dict], new: list[dict], hand: dict) -> tuple[dict, dict, dict]:
    """(renamed: old name -> today's name, dropped: old name -> {type, default}, enums: old
    name -> enum_map, for the renamed enums whose choices moved) of a filter."""
    by_name = {p["name"].lower(): p for p in new}
    renames = {**PARAMETER_RENAMES, **hand.get("renamed", {})}
    by_name.update({o.lower(): by_name[n.lower()] for o, n in renames.items()
                    if n.lower() in by_name})
    taken = {p["name"].lower() for p in old}
    renamed, dropped, unmatched = {}, {}, []
    old = [p for p in old if p["name"] != hand.get("choose_by")]
    for p in old:
        same = by_name.get(p["name"].lower())
        if same is not None:
            taken.add(same["name"].lower())
            if same["name"] != p["name"]:
                renamed[p["name"]] = same["name"]
            continue
        # same GUI label (and not a name the old filter still had): the parameter was renamed
        candidates = [q for q in new if q["name"].lower() not in taken and p["label"]
                      and q["label"].strip().lower() == p["label"].strip().lower()]
        if len(candidates) == 1:
            renamed[p["name"]] = candidates[0]["name"]
            taken.add(candidates[0]["name"].lower())
        else:
            unmatched.append(p)
    # else the one old parameter of a type left over and the one new parameter of that type
    # the old filter lacked: renamed too (ToAll -> allLayers in the 2016 matrix filters)
    fresh = [q for q in new if q["name"].lower() not in taken]
    for p in unmatched:
        same_old = [o for o in unmatched if o["type"] == p["type"]]
        same_new = [q for q in fresh if q["type"] == p["type"]]
        if len(same_old) == 1 and len(same_new) == 1:
            renamed[p["name"]] = same_new[0]["name"]
        else:
            dropped[p["name"]] = {"type": p["type"], "default": p["default"],
                                  "harmless": p["name"] in hand.get("harmless", [])}
    by_new = {q["name"]: q for q in new}
    enums = {o: enum_map(p, by_new[n]) for p in old
             if (o := p["name"]) in renamed and (n := renamed[o]) in by_new}
    return renamed, dropped, {o: m for o, m in enums.items() if m}


def spans(releases: list[str]) -> str:
    """"first .. last" of the releases a name was in (one name where they are the same)."""
    return releases[0] if releases[0] == releases[-1] else f"{releases[0]} .. {releases[-1]}"


def main(repo: str) -> dict:
    today = {key: f for key, f in release(repo, TODAY).items() if f["python"]}
    filters: dict[str, dict] = {}
    for tag in RELEASES:
        for key, old in release(repo, tag).items():
            new = successor(old, today, key)
            if new is None:
                continue
            renamed, dropped, enums = parameter_map(old["params"], new["params"], new)
            entry = filters.setdefault(old["name"], {
                "python": new["python"], "name": new["name"], "releases": [],
                "renamed": {}, "dropped": {}, "enums": {}})
            for extra in ("fixed", "meshset", "noop", "choose_by", "choices"):
                if extra in new:
                    entry[extra] = new[extra]
            if entry["python"] != new["python"]:
                entry.setdefault("conflicts", []).append(f"{tag}: {new['python']}")
                continue
            entry["releases"].append(LABELS.get(tag, tag))
            entry["renamed"].update(renamed)
            entry["enums"].update(enums)
            for name in entry["renamed"]:
                entry["dropped"].pop(name, None)
            for name, what in dropped.items():
                if name in entry["renamed"]:
                    continue
                entry["dropped"].setdefault(name, {**what, "releases": []})["releases"].append(
                    LABELS.get(tag, tag))
    filters = {name: entry for name, entry in sorted(filters.items())
               if name != entry["name"] or entry["renamed"] or entry["dropped"]
               or entry["enums"]}
    for entry in filters.values():
        for what in entry["dropped"].values():
            what["releases"] = spans(what["releases"])
        entry["releases"] = spans(entry["releases"])
    return {"made_from": "github.com/cnr-isti-vclab/meshlab, tags " + ", ".join(RELEASES)
                         + f"; today = {TODAY}", "filters": filters,
            "today": {f["name"]: {"python": f["python"],
                                  "params": {p["name"]: p["label"] for p in f["params"]},
                                  "enums": {p["name"]: p["choices"] for p in f["params"]
                                            if p.get("choices")}}
                      for f in sorted(today.values(), key=lambda f: f["name"])}}


def check(repo: str) -> None:
    from vbao_mesh.meshlab import mlx  # the table installed beside it is the one checked
    for tag in RELEASES + [TODAY]:
        filters = release(repo, tag)
        counts = {"runs": 0, "files": 0, "no successor": 0, "other": 0}
        others = []
        for (_, ident), f in filters.items():
            given = [{**p, "default": "0"} if p["type"] == "RichMesh" else p
                     for p in f["params"] if p["default"] is not None or p["type"] == "RichMesh"]
            if ident.startswith("xml:"):  # as MeshLab <= 2020 wrote them: untyped <xmlparam>s
                step = (f'<xmlfilter name="{f["name"]}">'
                        + "".join(f'<xmlparam name="{p["name"]}" value="{p["default"]}"/>'
                                  for p in given) + "</xmlfilter>")
            else:
                step = (f'<filter name="{f["name"]}">'
                        + "".join(f'<Param type="{p["type"]}" name="{p["name"]}" '
                                  f'value="{p["default"]}"/>' for p in given) + "</filter>")
            try:
                mlx.parse_script(f"<FilterScript>{step}</FilterScript>")
                counts["runs"] += 1
            except ValueError as error:
                gone = ("not a filter pymeshlab", "removed this", "pymeshlab has no filter")
                why = ("files" if "files" in str(error) else "no successor"
                       if any(text in str(error) for text in gone) else "other")
                counts[why] += 1
                if why == "other":
                    others.append(str(error))
        print(f"{LABELS.get(tag, tag)}: {len(filters)} filters, "
              + ", ".join(f"{n} {what}" for what, n in counts.items()))
        for error in others:
            print(f"    {error[:160]}")


if __name__ == "__main__":
    if sys.argv[1] == "--check":
        check(sys.argv[2])
    else:
        json.dump(main(sys.argv[1]), sys.stdout, indent=1, sort_keys=False)
        print()
