"""The reference part of docs/cli.md, generated from the argparse parsers of `vbao`, so that it
cannot drift from them: `python -m vbao_mesh.cli.reference docs/cli.md` rewrites everything
below the file's MARKER line (the hand-written text above it stays) and tests/test_docs.py fails
when the file differs from what this makes now."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .main import build_parser

MARKER = ("<!-- Generated from the parsers by `python -m vbao_mesh.cli.reference docs/cli.md`: "
          "edit the parsers, not the text below. -->")
USAGE_WIDTH = 96  # characters per usage line, whatever the terminal


def subcommands(parser: argparse.ArgumentParser) -> dict[str, tuple[str, argparse.ArgumentParser]]:
    """Each subcommand's name -> (one-line summary, its parser), in the order `vbao -h` lists."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            summaries = {choice.dest: choice.help for choice in action._choices_actions}
            return {name: (summaries[name], sub) for name, sub in action.choices.items()}
    return {}


def usage(parser: argparse.ArgumentParser) -> str:
    """The parser's usage lines, wrapped at USAGE_WIDTH."""
    formatter = argparse.HelpFormatter(parser.prog, width=USAGE_WIDTH)
    formatter.add_usage(parser.usage, parser._actions, parser._mutually_exclusive_groups)
    return formatter.format_help().strip()


def option_rows(parser: argparse.ArgumentParser) -> list[str]:
    """One Markdown table row per argument: its spellings and metavar, and its help."""
    rows = []
    for action in parser._actions:
        if action.help == argparse.SUPPRESS or isinstance(action, argparse._HelpAction):
            continue
        metavar = action.metavar or (action.dest.upper() if action.option_strings else action.dest)
        if isinstance(metavar, tuple):
            metavar = " ".join(metavar)
        if action.choices and not action.metavar:
            metavar = "{" + ",".join(map(str, action.choices)) + "}"
        takes = action.nargs != 0
        names = ", ".join(f"{name} {metavar}" if takes else name
                          for name in action.option_strings) or metavar
        if action.nargs in ("+", "*"):
            names += " ..."
        text = (action.help or "") % {**vars(action), "prog": parser.prog}
        names = names.replace("|", "\\|")  # a table cell ends at a bare |, code or not
        rows.append(f"| `{names}` | {markdown(text)} |")
    return rows


def markdown(text: str) -> str:
    """Plain help text as Markdown that shows it as written (no tags, emphasis or table cells)."""
    for plain, escaped in (("&", "&amp;"), ("<", "&lt;"), (">", "&gt;"), ("|", "&#124;"),
                           ("*", "\\*"), ("_", "\\_")):
        text = text.replace(plain, escaped)
    return text


def section(name: str, summary: str, parser: argparse.ArgumentParser) -> list[str]:
    """The Markdown of one subcommand."""
    lines = [f"### vbao {name}", "", markdown(f"{summary[0].upper()}{summary[1:]}.")]
    if parser.description:
        lines += ["", markdown(parser.description)]
    lines += ["", "```text", usage(parser), "```", "", "| argument | meaning |", "|---|---|",
              *option_rows(parser)]
    if parser.epilog:
        lines += ["", markdown(parser.epilog)]
    return lines + [""]


def reference() -> str:
    """The generated text: the top-level options, then every subcommand."""
    parser = build_parser()
    lines = [MARKER, "", "## Commands", "", "```text", usage(parser), "```", "",
             "| argument | meaning |", "|---|---|",
             *[row for row in option_rows(parser) if not row.startswith("| `COMMAND")], "",
             "| command | what it does |", "|---|---|"]
    commands = subcommands(parser)
    lines += [f"| [`vbao {name}`](#vbao-{name}) | {markdown(summary)} |"
              for name, (summary, _) in commands.items()]
    lines.append("")
    for name, (summary, sub) in commands.items():
        lines += section(name, summary, sub)
    return "\n".join(lines).rstrip() + "\n"


def updated(text: str) -> str:
    """`text` (docs/cli.md) with everything from its MARKER line on replaced by `reference()`;
    ValueError when it has no MARKER line."""
    head, marker, _ = text.partition(MARKER)
    if not marker:
        raise ValueError(f"no line {MARKER!r} to generate the reference below")
    return head + reference()


def main(argv: list[str] | None = None) -> int:
    """Rewrite the reference part of the file named (docs/cli.md) in place."""
    arguments = sys.argv[1:] if argv is None else argv
    if len(arguments) != 1:
        print("usage: python -m vbao_mesh.cli.reference docs/cli.md", file=sys.stderr)
        return 2
    path = Path(arguments[0])
    try:
        path.write_text(updated(path.read_text(encoding="utf-8")), encoding="utf-8")
    except (OSError, ValueError) as error:
        print(f"{path}: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
