"""docs/cli.md is the CLI's own reference: regenerated here and compared, so it stays current."""

from __future__ import annotations

from pathlib import Path

from graspsrl.cli.docs import cli_docs

PAGE = Path(__file__).resolve().parents[2] / "docs" / "cli.md"


def test_docs_cli_md_is_what_the_cli_generates():
    text = cli_docs()
    assert PAGE.read_text() == text, (
        "docs/cli.md is stale: regenerate it with `python -m graspsrl.cli.docs > docs/cli.md`"
    )
    for command in ("collect", "rl train", "rl eval", "experiment run", "compare"):
        assert f"## `graspsrl {command}`" in text
    assert "`--dry-run`" in text and "`--policy <str>`" in text
