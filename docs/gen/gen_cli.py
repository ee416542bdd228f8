"""The command-line reference: every ``quadsim`` command's ``--help``, captured from the parsers themselves.

``quadsim.cli.build_parser()`` holds the top-level parser and the commands it parses; the commands of
``quadsim.cli.DELEGATED`` (and ``campaign report``) and each ``quadsim bench NAME`` build their parsers inside their
own ``main(argv)``, so each is run with ``--help`` and its output kept, exactly what a user sees.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import io
import os


def _captured(run, argv: list[str]) -> str:
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        run(argv)
    return out.getvalue().rstrip()


def helps() -> list[tuple[str, str]]:
    """(command, --help text) for every command, in the order of ``quadsim --help``."""
    os.environ["COLUMNS"] = "110"  # argparse wraps at the terminal's width: one width for the page
    from quadsim import cli

    parser = cli.build_parser()
    (commands,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    out = [("quadsim", parser.format_help().rstrip())]
    for name in commands.choices:
        out.append((f"quadsim {name}", _captured(cli.main, [name, "--help"])))
        if name == "campaign":
            out.append(("quadsim campaign report", _captured(cli.main, ["campaign", "report", "--help"])))
        if name == "bench":
            for bench in cli.BENCHMARKS:
                module = importlib.import_module(f"quadsim.benchmarks.{bench}")
                out.append((f"quadsim bench {bench}", _captured(module.main, ["--help"])))
    return out


def markdown() -> str:
    parts = []
    for command, text in helps():
        parts.append(f"## `{command}`\n\n```text\n{text}\n```\n")
    return "\n".join(parts)


if __name__ == "__main__":
    print(markdown())
