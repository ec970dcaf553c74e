"""How `vbao` ends on an error: its exit codes, and an error's text as one line. Light (no
library is imported), so that the command line can say so before any subcommand is loaded."""
from __future__ import annotations

EXIT_OK, EXIT_INTERNAL, EXIT_INPUT = 0, 1, 2


def one_line(text: str) -> str:
    """`text` with its line breaks and other unprintable characters escaped (\\n, \\x1b,
    \\udcff for a byte of a name that is no UTF-8): no name in an error adds a line to it."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape", "backslashreplace")
                   .decode("ascii") for c in text)
