"""`python -m vbao_mesh`: the `vbao` command line."""
import sys

from .cli import main

sys.exit(main())
