"""`locbench datasets generate`: simulate a world into the cache. `register(datasets_app)` adds it to
the `datasets` sub-app of locbench.datasets.cli (locbench.cli does this when it mounts the sub-apps).

Library errors propagate as LocbenchError subclasses; the core CLI turns them into exit codes.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Optional

import typer

from locbench.datasets.cli import SIZE_HELP, size_option


def _disk_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


def generate(name: str = typer.Argument(..., help="a simulated world: synthetic-town or synthetic-room"),
             size: str = typer.Option("default", "--size", help=SIZE_HELP, callback=size_option),
             seed: int = typer.Option(0, "--seed"),
             out: Optional[Path] = typer.Option(None, "--out", help="cache root to write into "
                                                "(default $LOCBENCH_CACHE_DIR or ~/.cache/locbench)"),
             force: bool = typer.Option(False, "--force", help="regenerate even when cached"),
             progress: bool = typer.Option(True, "--progress/--no-progress")) -> None:
    """Generate a simulated world into the cache (no-op when it is already there)."""
    from locbench.sim.worlds import WORLDS, world_folder

    if name not in WORLDS:
        from locbench.errors import UnknownNameError

        raise UnknownNameError("simulated world", name, list(WORLDS))
    start = time.perf_counter()
    folder, generated = world_folder(name, size=size, seed=seed, cache_dir=out, progress=progress,
                                     force=force)
    seconds = time.perf_counter() - start
    manifest = json.loads((folder / "dataset.json").read_text())
    scans = sum(m["metadata"]["scans"] for m in manifest["sequences"].values())
    report = {"world": name, "size": size, "seed": seed, "folder": str(folder), "generated_now": generated,
              "seconds": round(seconds, 2), "scans": scans,
              "scans_per_second": round(scans / seconds, 1) if generated else None,
              "points_per_scan_mean": round(manifest["metadata"]["points_per_scan_mean"]),
              "disk_mb": round(_disk_bytes(folder) / 1e6, 1)}
    typer.echo(json.dumps(report, indent=1))


def register(datasets_app: typer.Typer) -> None:
    """Add `generate` to the `locbench datasets` sub-app."""
    datasets_app.command("generate")(generate)
