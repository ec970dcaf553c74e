"""Run a benchmark script with the package and kernels of another checkout (run from the
repository root):

    .venv/bin/python benchmarks/in_tree.py TREE benchmarks/SCRIPT.py [ARGS ...]

TREE is a source tree (`git worktree add --detach /tmp/before main`, say): its vbao_mesh and
its kernels/*.cl are used in place of what this venv has installed, and SCRIPT (of this checkout)
runs as `__main__` with ARGS. A script run directly from another folder would still import the
installed package (Python puts the script's own folder, not the working folder, on the path).
"""
from __future__ import annotations

import runpy
import sys
from pathlib import Path


def main() -> None:
    if len(sys.argv) < 3:
        sys.exit(__doc__.splitlines()[0])
    tree, script, *args = sys.argv[1:]
    sys.path.insert(0, str(Path(tree).resolve()))
    import vbao_mesh
    import vbao_mesh.engine.opencl as opencl
    opencl.shipped_file = lambda folder, name: Path(tree).resolve() / folder / name
    print(f"package {Path(vbao_mesh.__file__).parent}, kernels "
          f"{opencl.shipped_file('kernels', 'coverage.cl').parent}", flush=True)
    sys.argv = [script, *args]
    runpy.run_path(script, run_name="__main__")


if __name__ == "__main__":
    main()
