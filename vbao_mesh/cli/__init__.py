"""The `vbao` command line (`main`; `run`, the program), one module per subcommand."""
from .main import main, run

__all__ = ["main", "run"]
