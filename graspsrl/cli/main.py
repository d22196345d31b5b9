"""``graspsrl``: the typer app. Each stage module adds its commands via ``register(app)``.

A command parses flags, builds a config, calls one library function and renders the
result. Errors a user can act on (:class:`graspsrl.errors.GraspSRLError`) become one line
on stderr and a non-zero exit; anything unexpected too (set ``GRASPSRL_DEBUG=1`` for the
traceback).
"""

from __future__ import annotations

import importlib
import os
import sys

import typer

from graspsrl.errors import GraspSRLError

# Stage modules, in the order of the data flow. Each defines ``register(app)``.
STAGES = (
    "graspsrl.cli.rollout",
    "graspsrl.cli.data",
    "graspsrl.cli.preprocess",
    "graspsrl.cli.srl",
    "graspsrl.cli.rl",
    "graspsrl.cli.export",
    "graspsrl.cli.share",
    "graspsrl.cli.pipeline",
)


def build_app() -> typer.Typer:
    app = typer.Typer(
        name="graspsrl",
        help="Visual grasping in clutter: collect → preprocess → SRL → RL → export.",
        no_args_is_help=True,
        pretty_exceptions_enable=False,
        add_completion=False,
    )
    for name in STAGES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # stage not installed in this build
            raise
        module.register(app)
    return app


def main(argv: list[str] | None = None) -> None:
    """Console entry point."""
    app = build_app()
    try:
        rc = app(args=argv, standalone_mode=False)
        if isinstance(rc, int) and rc != 0:
            raise SystemExit(rc)
    except GraspSRLError as exc:
        print(f"error: {exc}", file=sys.stderr)
        raise SystemExit(exc.exit_code) from None
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        raise SystemExit(130) from None
    except SystemExit:
        raise
    except Exception as exc:  # noqa: BLE001 - the last line of defence: no traceback
        import click

        if isinstance(exc, click.exceptions.ClickException):
            exc.show()
            raise SystemExit(exc.exit_code) from None
        if isinstance(exc, click.exceptions.Abort):
            print("error: aborted", file=sys.stderr)
            raise SystemExit(1) from None
        if os.environ.get("GRASPSRL_DEBUG"):
            raise
        first = str(exc).splitlines()[0] if str(exc) else ""
        print(f"error: {type(exc).__name__}: {first}", file=sys.stderr)
        raise SystemExit(1) from None


if __name__ == "__main__":
    main()
