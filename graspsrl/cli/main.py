"""``graspsrl``: the typer app. Each stage module adds its commands via ``register(app)``.

A command parses flags, builds a config, calls one library function and renders the
result. Errors a user can act on (:class:`graspsrl.errors.GraspSRLError`) become one line
on stderr and exit 2; a usage error (a missing argument, an unknown option, a bad value)
prints typer's usage line, then one ``error:`` line, and exits 2; anything unexpected is one
line and exit 1 (set ``GRASPSRL_DEBUG=1`` for the traceback). ``graspsrl --version`` prints
the package's version.
"""

from __future__ import annotations

import importlib
import os
import sys

import typer

from graspsrl import __version__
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
    "graspsrl.cli.experiment",
)


def build_app() -> typer.Typer:
    app = typer.Typer(
        name="graspsrl",
        help=(
            "Visual grasping in clutter: collect → preprocess → SRL → RL → export. Dataset "
            "locations may be fsspec URLs (s3://…); any command takes --storage-options JSON "
            "for their endpoint and credentials (else the AWS environment variables)."
        ),
        no_args_is_help=True,
        pretty_exceptions_enable=False,
        add_completion=False,
    )
    app.callback(invoke_without_command=True)(_root)
    for name in STAGES:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue  # stage not installed in this build
            raise
        module.register(app)
    return app


def _version(value: bool) -> None:
    if value:
        typer.echo(f"graspsrl {__version__}")
        raise typer.Exit()


def _root(
    ctx: typer.Context,
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Visual grasping in clutter: collect → preprocess → SRL → RL → export."""
    if ctx.invoked_subcommand is None:
        typer.echo(ctx.get_help())


STORAGE_FLAG = "--storage-options"


def take_storage_options(argv: list[str]) -> tuple[list[str], str | None]:
    """Remove ``--storage-options JSON`` (or ``=JSON``) from anywhere in ``argv``.

    Every command that takes a dataset location accepts it, so it is read here once, before
    the command's own flags: fsspec options (``endpoint_url``, ``key``, ``secret``, …) for
    ``s3://`` and other URLs. See :mod:`graspsrl.datasets.store`.
    """
    rest: list[str] = []
    value: str | None = None
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg == STORAGE_FLAG:
            if i + 1 >= len(argv):
                raise GraspSRLError(f"{STORAGE_FLAG} needs a JSON object")
            value, i = argv[i + 1], i + 2
            continue
        if arg.startswith(STORAGE_FLAG + "="):
            value = arg[len(STORAGE_FLAG) + 1 :]
        else:
            rest.append(arg)
        i += 1
    return rest, value


def main(argv: list[str] | None = None) -> None:
    """Console entry point."""
    app = build_app()
    try:
        from graspsrl.datasets.store import set_storage_options

        argv, options = take_storage_options(list(sys.argv[1:] if argv is None else argv))
        set_storage_options(options)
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
        code = _show_typer_error(exc)
        if code is not None:
            raise SystemExit(code) from None
        if os.environ.get("GRASPSRL_DEBUG"):
            raise
        first = str(exc).splitlines()[0] if str(exc) else ""
        print(f"error: {type(exc).__name__}: {first}", file=sys.stderr)
        raise SystemExit(1) from None


def _click_classes() -> tuple[type, ...]:
    """The exception bases typer raises: its bundled click copy's (typer >= 0.29 derives
    them from ``typer.TyperException``) and, for older typers, click's own."""
    bases: list[type] = [typer.TyperException] if hasattr(typer, "TyperException") else []
    try:
        import click

        bases += [click.exceptions.ClickException, click.exceptions.Abort]
    except ImportError:  # pragma: no cover - typer >= 0.29 needs no click
        pass
    return tuple(bases)


def _show_typer_error(exc: Exception) -> int | None:
    """Print a typer/click exception the graspsrl way; its exit code, or None if it is none.

    A usage error: typer's usage line, then ``error: MESSAGE (see 'CMD --help')`` (exit 2);
    ``graspsrl`` or a group with no arguments: the help (exit 2, as click does); an abort
    (Ctrl-C at a prompt): ``error: aborted`` (exit 1).
    """
    if not isinstance(exc, _click_classes()):
        return None
    ctx = getattr(exc, "ctx", None)
    if type(exc).__name__ == "NoArgsIsHelpError":
        exc.show()  # type: ignore[attr-defined]  # the help (typer's rich help prints itself)
        return 2
    if ctx is not None:  # a UsageError: where the user went wrong
        print(ctx.get_usage(), file=sys.stderr)
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        print(f"error: {message} (see '{ctx.command_path} --help')", file=sys.stderr)
        return int(getattr(exc, "exit_code", 2))
    if hasattr(exc, "format_message"):
        print(f"error: {exc.format_message()}", file=sys.stderr)
        return int(getattr(exc, "exit_code", 1))
    print("error: aborted", file=sys.stderr)
    return 1


if __name__ == "__main__":
    main()
