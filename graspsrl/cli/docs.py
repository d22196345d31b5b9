"""``docs/cli.md``, generated from the CLI itself (typer's ``utils docs`` renderer).

    python -m graspsrl.cli.docs > docs/cli.md

``tests/cli/test_cli_docs.py`` regenerates it and compares, so the page follows every change
to a command, a flag or a help text.
"""

from __future__ import annotations

import sys

HEADER = (
    "<!-- Generated from the CLI: `python -m graspsrl.cli.docs > docs/cli.md`. Do not edit: "
    "tests/cli/test_cli_docs.py fails when this page and the CLI differ. -->\n\n"
)


def cli_docs() -> str:
    """The markdown reference of every ``graspsrl`` command, option and argument."""
    import typer
    import typer.cli

    from graspsrl.cli.main import build_app

    command = typer.main.get_command(build_app())
    ctx = typer.Context(command)
    body = typer.cli.get_docs_for_click(obj=command, ctx=ctx, name="graspsrl")
    lines = [line.rstrip() for line in body.strip().splitlines()]
    return HEADER + "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.stdout.write(cli_docs())
