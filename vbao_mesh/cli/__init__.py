"""The `vbao` command line (`main`), one module per subcommand."""
from .main import main

__all__ = ["main"]
