"""`locbench datasets ...`: list and info (with a PNG plot). Mounted by locbench.cli, which also adds
`generate` from locbench.sim.cli (the simulated worlds build on datasets, not the reverse).

Library errors propagate as LocbenchError subclasses; the core CLI turns them into exit codes.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Optional

import typer

app = typer.Typer(help="List, inspect and generate datasets.", no_args_is_help=True, rich_markup_mode=None)

SIZE_HELP = "size of a simulated world: quick (tests, seconds) or default (the main job)"


def _registry():
    from locbench.plugins import get_registry

    return get_registry()


def _open(selector: str, size: str, seed: int, progress: bool = True):
    from locbench.registry import DatasetOptions

    return _registry().open_dataset(selector, DatasetOptions(size=size, seed=seed, progress=progress))


def size_option(value: str) -> str:
    if value not in ("quick", "default"):
        raise typer.BadParameter("must be quick or default")
    return value


@app.command("list")
def list_datasets() -> None:
    """Registered datasets: simulated worlds (NAME) and loaders (NAME:PATH)."""
    from rich.console import Console
    from rich.table import Table

    table = Table("name", "use as", "plugin", "description")
    for spec in _registry().datasets.values():
        table.add_row(spec.name, f"{spec.name}:PATH" if spec.takes_path else spec.name, spec.plugin,
                      spec.description)
    Console().print(table)


def dataset_summary(dataset, frames_to_sample: int = 3) -> dict:
    """Route length, splits, frame counts and points per scan (a few frames read per sequence)."""
    import numpy as np

    rows = {}
    for name, seq in dataset.sequences.items():
        row = {"frames": len(seq)}
        if seq.poses is not None and len(seq) > 1:
            row["route_m"] = round(float(np.linalg.norm(np.diff(seq.frame_poses[:, :3, 3], axis=0), axis=1).sum()), 1)
        ts = seq.frame_timestamps
        row["duration_s"] = round(float(ts[-1] - ts[0]), 2) if len(ts) else 0.0
        picks = np.unique(np.linspace(0, len(seq) - 1, min(frames_to_sample, len(seq))).astype(int))
        row["points_per_scan"] = int(np.mean([len(seq[int(i)].points) for i in picks]))
        role = [r for r in ("map", "validation", "query") if name in getattr(dataset.splits, r)]
        row["role"] = role[0] if role else "-"
        rows[name] = row
    return {"name": dataset.name,
            "splits": {"map": list(dataset.splits.map), "validation": list(dataset.splits.validation),
                       "query": list(dataset.splits.query)},
            "metadata": {k: v for k, v in dataset.metadata.items() if not isinstance(v, (dict, list))},
            "sequences": rows}


def plot_dataset(dataset, path: Path) -> None:
    """PNG: ground-truth routes of all sequences by role (left) and one map scan from above (right)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"map": "tab:blue", "validation": "tab:green", "query": "tab:red"}
    fig, (ax_route, ax_scan) = plt.subplots(1, 2, figsize=(13, 6))
    for role in ("map", "validation", "query"):
        for k, seq in enumerate(dataset.split(role)):
            if seq.poses is None:
                continue
            xyz = seq.frame_poses[:, :3, 3]
            ax_route.plot(xyz[:, 0], xyz[:, 1], ".-", ms=2, lw=0.6, color=colors[role], alpha=0.7,
                          label=role if k == 0 else None)
    ax_route.set_aspect("equal", adjustable="datalim")
    ax_route.set_xlabel("x (m)")
    ax_route.set_ylabel("y (m)")
    ax_route.set_title(f"{dataset.name}: ground-truth routes")
    ax_route.legend(loc="best")
    seq = dataset.split("map")[0]
    frame = seq[len(seq) // 2]
    pts = frame.points
    order = pts[:, 2].argsort()
    sc = ax_scan.scatter(pts[order, 0], pts[order, 1], c=pts[order, 2], s=0.2, cmap="viridis")
    fig.colorbar(sc, ax=ax_scan, label="z (m, sensor frame)")
    ax_scan.set_aspect("equal", adjustable="datalim")
    ax_scan.set_title(f"{seq.name} frame {frame.index}: {len(pts)} points, sensor frame")
    ax_scan.set_xlabel("x (m)")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


@app.command()
def info(name: str = typer.Argument(..., help="NAME or KIND:PATH"),
         plot: Optional[Path] = typer.Option(None, "--plot", help="write a PNG of routes and one scan"),
         size: str = typer.Option("quick", "--size", help=SIZE_HELP, callback=size_option),
         seed: int = typer.Option(0, "--seed", help="Seed of the generator (or loader)."),
         as_json: bool = typer.Option(False, "--json", help="print JSON instead of a table")) -> None:
    """Splits, frame counts, route length and points per scan of a dataset."""
    dataset = _open(name, size, seed)
    summary = dataset_summary(dataset)
    if as_json:
        typer.echo(json.dumps(summary, indent=1, default=str))
    else:
        from rich.console import Console
        from rich.table import Table

        console = Console()
        meta = summary["metadata"]
        console.print(f"[bold]{dataset.name}[/bold]  environment={meta.get('environment')}  "
                      f"sensor={meta.get('sensor')}  recall radius={meta.get('recall_radius_m')} m")
        for role, names in summary["splits"].items():
            console.print(f"  {role}: {', '.join(names) or '-'}")
        table = Table("sequence", "role", "frames", "route (m)", "duration (s)", "points/scan")
        for seq_name, row in summary["sequences"].items():
            table.add_row(seq_name, row["role"], str(row["frames"]), str(row.get("route_m", "-")),
                          str(row["duration_s"]), str(row["points_per_scan"]))
        console.print(table)
    if plot is not None:
        plot_dataset(dataset, plot)
        typer.echo(f"wrote {plot}")
