"""`locbench datasets ...`: list, info (with a PNG plot) and convert. Mounted by locbench.cli, which
also adds `generate` from locbench.sim.cli (the simulated worlds build on datasets, not the reverse).

Library errors propagate as LocbenchError subclasses; the core CLI turns them into exit codes.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Optional

import typer

app = typer.Typer(help="List, inspect and generate datasets.", no_args_is_help=True, rich_markup_mode=None)

SIZE_HELP = "size of a simulated world: quick (tests, seconds) or default (the main job)"


def _registry():
    from locbench.plugins import get_registry

    return get_registry()


OPTION_HELP = "a dataset option KEY=VALUE (VALUE read as YAML, e.g. tf_frames=[map,base_link]); repeatable"


def _params(options: list[str] | None) -> dict:
    """dataset_options from repeated --option KEY=VALUE (the loader validates keys and values)."""
    import yaml

    params = {}
    for item in options or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise typer.BadParameter(f"expected KEY=VALUE, got {item!r}", param_hint="--option")
        params[key.strip()] = yaml.safe_load(value)
    return params


def _open(selector: str, size: str, seed: int, progress: bool = True, options: list[str] | None = None):
    from locbench.registry import DatasetOptions

    return _registry().open_dataset(selector, DatasetOptions(size=size, seed=seed, progress=progress,
                                                             params=_params(options)))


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
        for key in ("scans_outside_poses", "scans_outside_ground_truth"):
            if key in seq.metadata:
                row["scans_dropped"] = int(seq.metadata[key])
        rows[name] = row
    return {"name": dataset.name,
            "splits": {"map": list(dataset.splits.map), "validation": list(dataset.splits.validation),
                       "query": list(dataset.splits.query)},
            "metadata": {k: v for k, v in dataset.metadata.items() if not isinstance(v, (dict, list))},
            "sequences": rows, **({"bags": dataset.metadata["bags"]} if "bags" in dataset.metadata else {})}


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
         option: Optional[list[str]] = typer.Option(None, "--option", "-o", help=OPTION_HELP),
         as_json: bool = typer.Option(False, "--json", help="print JSON instead of a table")) -> None:
    """Splits, frame counts, route length and points per scan of a dataset (bags: every topic too)."""
    dataset = _open(name, size, seed, options=option)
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
        table = Table("sequence", "role", "frames", "route (m)", "duration (s)", "points/scan",
                      "dropped (no pose)")
        for seq_name, row in summary["sequences"].items():
            table.add_row(seq_name, row["role"], str(row["frames"]), str(row.get("route_m", "-")),
                          str(row["duration_s"]), str(row["points_per_scan"]), str(row.get("scans_dropped", "-")))
        console.print(table)
        for bag, info in summary.get("bags", {}).items():
            topics = Table("topic", "type", "messages", "rate (Hz)", "duration (s)",
                           title=f"bag {bag} ({info['storage']}): scans from {info['points_topic']}, "
                                 f"poses from {info['pose_source']}")
            for topic, t in info["topics"].items():
                topics.add_row(topic, t["type"], str(t["messages"]), str(t["rate_hz"] or "-"), str(t["duration_s"]))
            console.print(topics)
    if plot is not None:
        plot_dataset(dataset, plot)
        typer.echo(f"wrote {plot}")


def _disk_bytes(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.rglob("*") if p.is_file())


@app.command()
def convert(source: str = typer.Argument(..., help="NAME or KIND:PATH, e.g. rosbag:run.bag"),
            destination: Path = typer.Argument(..., help="new folder (must not exist or be empty)"),
            size: str = typer.Option("quick", "--size", help=SIZE_HELP, callback=size_option),
            seed: int = typer.Option(0, "--seed", help="Seed of the generator (or loader)."),
            option: Optional[list[str]] = typer.Option(None, "--option", "-o", help=OPTION_HELP),
            progress: bool = typer.Option(True, "--progress/--no-progress",
                                          help="Show progress while converting.")) -> None:
    """Write any dataset into the folder layout (scans decoded once; read back as folder:DST)."""
    from locbench.datasets.folder import write_folder_dataset

    start = time.perf_counter()
    dataset = _open(source, size, seed, progress, options=option)
    written = write_folder_dataset(dataset, destination, progress=progress)
    seconds = time.perf_counter() - start
    frames = sum(written.values())
    typer.echo(json.dumps({"source": source, "destination": str(destination), "sequences": written,
                           "frames": frames, "seconds": round(seconds, 2),
                           "frames_per_second": round(frames / seconds, 1) if seconds > 0 else None,
                           "disk_mb": round(_disk_bytes(destination) / 1e6, 1),
                           "open_as": f"folder:{destination}"}, indent=1))
