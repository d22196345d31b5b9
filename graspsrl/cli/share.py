"""``graspsrl card``, ``pack``, ``unpack``, ``merge``, ``push``, ``pull``: sharing a dataset."""

from __future__ import annotations

from pathlib import Path

import typer

from graspsrl.cli.common import console, counting, print_json


def card_cmd(
    data: Path = typer.Argument(..., help="Local dataset directory."),
    license: str = typer.Option(None, "--license", help="License id stored in the card."),
) -> None:
    """(Re)write the dataset card README.md and its sheet.png from the store."""
    from graspsrl.datasets.card import write_card

    path = write_card(data, license=license)
    console.print(f"[green]card[/] → {path} (+ {path.with_name('sheet.png').name})")


def pack_cmd(
    data: Path = typer.Argument(..., help="Local dataset directory."),
    out: Path = typer.Argument(..., help="The pack to write (.zip)."),
    overwrite: bool = typer.Option(False, "--overwrite", help="Replace an existing pack."),
) -> None:
    """Write the dataset as one zip (read in place by open_dataset) plus OUT.zip.sha256."""
    from graspsrl.datasets.pack import pack

    with counting("pack") as on_file:
        r = pack(data, out, overwrite=overwrite, on_file=on_file)
    console.print(
        f"[green]packed[/] {r.files} files, {r.bytes / 2**20:.2f} MiB "
        f"({r.bytes / max(r.source_bytes, 1):.3f}× the directory) in {r.seconds:.1f} s → {r.out}"
    )
    print(f"{r.sha256}  {r.out.name}")


def unpack_cmd(
    pack: Path = typer.Argument(..., help="A .zip pack."),
    out: Path = typer.Argument(..., help="Directory to create."),
) -> None:
    """Extract a pack into a dataset directory (checked against PACK.sha256 if present)."""
    from graspsrl.datasets.pack import unpack

    with counting("unpack") as on_file:
        path = unpack(pack, out, on_file=on_file)
    console.print(f"[green]unpacked[/] → {path}")


def merge_cmd(
    sources: list[str] = typer.Argument(..., help="Datasets (paths, URLs or packs)."),
    out: Path = typer.Option(..., "--out", "-o", help="Dataset directory to create."),
    episodes: str = typer.Option(None, "--episodes", help="LO:HI of each source's episodes."),
    success_only: bool = typer.Option(False, "--success-only", help="Successful episodes only."),
    json_out: bool = typer.Option(False, "--json", help="Print the result as JSON."),
) -> None:
    """Combine datasets of one world config, schema and level params (shards copied whole)."""
    from graspsrl.datasets.merge import merge, parse_range

    with counting("merge") as on_shard:
        r = merge(sources, out, episodes=parse_range(episodes), success_only=success_only,
                  on_shard=on_shard)  # fmt: skip
    if json_out:
        print_json({**r.__dict__, "out": str(r.out), "levels": list(r.levels),
                    "dropped_levels": list(r.dropped_levels)})  # fmt: skip
        return
    console.print(
        f"[green]merged[/] {len(sources)} → {r.episodes} episodes, {r.frames} frames, "
        f"{r.successes} successes, {r.shards} shards ({r.bytes_copied / 2**20:.2f} MiB copied, "
        f"{r.seconds:.1f} s) → {r.out}"
    )
    if r.dropped_levels:
        console.print(f"levels dropped (not in every source): {', '.join(r.dropped_levels)}")


def push_cmd(
    data: Path = typer.Argument(..., help="Local dataset directory or .zip pack."),
    repo_id: str = typer.Option(..., "--repo-id", help="Hugging Face dataset repo, user/name."),
    pack: bool = typer.Option(False, "--pack", help="Upload one .zip (+ .sha256, card)."),
    dry_run: bool = typer.Option(False, "--dry-run", help="List what would be uploaded."),
    private: bool = typer.Option(False, "--private", help="Create the repo private."),
    fmt: str = typer.Option(
        "zarr",
        "--format",
        help="zarr (the store; opens in place with hf://) or lerobot (a lossless LeRobot "
        "export, pushed the LeRobot way: the Hub's viewer shows it).",
    ),
    json_out: bool = typer.Option(False, "--json", help="Print the plan as JSON."),
) -> None:
    """Upload to the Hugging Face Hub (upload_folder / upload_file), card included."""
    from graspsrl.datasets.hub import push

    plan = push(data, repo_id, pack=pack, dry_run=dry_run, private=private, fmt=fmt)
    if json_out:
        print_json({"repo_id": plan.repo_id, "mode": plan.mode, "uploaded": plan.uploaded,
                    "bytes": plan.bytes, "files": [list(f) for f in plan.files]})  # fmt: skip
        return
    verb = "uploaded" if plan.uploaded else "would upload"
    for name, size in plan.files[:20]:
        print(f"{size:>12}  {name}")
    if len(plan.files) > 20:
        print(f"{'':>12}  … {len(plan.files) - 20} more")
    console.print(
        f"{verb} {len(plan.files)} files, {plan.bytes / 2**20:.2f} MiB to "
        f"datasets/{plan.repo_id} ({plan.mode})"
    )


def pull_cmd(
    repo_id: str = typer.Argument(..., help="Hugging Face dataset repo, user/name."),
    out: Path = typer.Option(None, "--out", "-o", help="Directory to create (default: ./name)."),
    revision: str = typer.Option(None, "--revision", help="Branch, tag or commit."),
) -> None:
    """Download a pushed dataset (store or pack) into a local dataset directory."""
    from graspsrl.datasets.hub import pull

    r = pull(repo_id, out if out is not None else Path(repo_id.split("/")[-1]), revision=revision)
    console.print(
        f"[green]pulled[/] {r.repo_id} ({r.mode}): {r.episodes} episodes, {r.frames} frames "
        f"→ {r.out}",
        highlight=False,
    )


def register(app: typer.Typer) -> None:
    app.command("card")(card_cmd)
    app.command("pack")(pack_cmd)
    app.command("unpack")(unpack_cmd)
    app.command("merge")(merge_cmd)
    app.command("push")(push_cmd)
    app.command("pull")(pull_cmd)
