"""Packaging: the declared pymeshlab floor is one known to import, and the sdist carries
everything the tests need."""
import configparser
import re
import shutil
import subprocess
import sys
import tarfile
from importlib import metadata
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# The oldest pymeshlab checked by hand to import beside pyopencl in either order
# (docs/developing.md, "The pymeshlab floor"); 2023.12.post3 fails: its bundled libsqlite3 lacks
# sqlite3_deserialize, which Python's _sqlite3 (imported by pytools) needs.
KNOWN_WORKING_FLOOR = "2025.7"


def version_tuple(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in re.findall(r"\d+", text)[:2])


def test_the_declared_pymeshlab_floor_is_the_one_known_to_work():
    config = configparser.ConfigParser()
    config.read(ROOT / "setup.cfg")
    requirements = config["options"]["install_requires"].split()
    floor = next(r for r in requirements if r.startswith("pymeshlab"))
    assert floor == f"pymeshlab>={KNOWN_WORKING_FLOOR}"
    assert version_tuple(metadata.version("pymeshlab")) >= version_tuple(KNOWN_WORKING_FLOOR)


def test_pymeshlab_imported_before_the_package_does_not_break_pyopencl():
    code = "import pymeshlab\nimport vbao_mesh\nimport sqlite3\nprint('ok')\n"
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0 and run.stdout == "ok\n", run.stderr


def test_the_sdist_carries_the_tests_their_data_kernels_filters_and_license(tmp_path):
    """Built from a clean copy of the tree: an old *.egg-info/SOURCES.txt would fill gaps."""
    tree = tmp_path / "tree"
    shutil.copytree(ROOT, tree, ignore=shutil.ignore_patterns(
        ".git", ".venv", "*.egg-info", "__pycache__", "build", "dist", ".pytest_cache"))
    build = ("import sys, setuptools.build_meta as backend\n"
             "print(backend.build_sdist(sys.argv[1]))\n")
    run = subprocess.run([sys.executable, "-c", build, str(tmp_path)], cwd=tree,
                         capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    with tarfile.open(tmp_path / run.stdout.split()[-1]) as sdist:
        names = {name.split("/", 1)[1] for name in sdist.getnames() if "/" in name}
    needed = {str(path.relative_to(ROOT)) for folder in ("tests", "kernels", "filters")
              for path in (ROOT / folder).rglob("*")
              if path.is_file() and "__pycache__" not in path.parts}
    needed |= {"LICENSE", "README.md", "setup.cfg", "pyproject.toml", "vbao_mesh/data/dragon.ply",
               "vbao_mesh/meshlab/history/meshlab-history.json", ".ci/meshlab_history.py"}
    assert needed <= names, sorted(needed - names)
