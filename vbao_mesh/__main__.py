"""`python -m vbao_mesh`: the `vbao` command line."""
import sys

from .cli import run

sys.exit(run())
