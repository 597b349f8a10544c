"""The study commands, added to the main app by `register(app)`:

    locbench scale --methods ...        the O(1)-vs-O(n) study (scale.json, scale.md, scale.png)
"""

from __future__ import annotations

from datetime import datetime
from pathlib import Path
from typing import Optional

import typer

from locbench.errors import ConfigError


def _parse_sizes(text: str) -> tuple[int, ...]:
    try:
        sizes = tuple(int(s) for s in text.split(",") if s.strip())
    except ValueError:
        raise ConfigError(f"--sizes: expected comma-separated integers such as 250,500,1000, got {text!r}") from None
    if not sizes or min(sizes) < 1:
        raise ConfigError(f"--sizes: map sizes must be positive, got {text!r}")
    return sizes


def _parse_options(items: list[str] | None) -> dict:
    """KEY=VALUE pairs; values are read as YAML scalars (numbers, booleans, strings)."""
    import yaml

    out = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ConfigError(f"--dataset-option: expected KEY=VALUE, got {item!r}")
        out[key.strip()] = yaml.safe_load(value)
    return out


def scale_command(
    methods: str = typer.Option(..., "--methods", "-m", help="Comma-separated method names."),
    sizes: str = typer.Option("250,500,1000,2000", "--sizes", help="Map sizes in frames, comma-separated."),
    dataset: str = typer.Option("synthetic-town", "--dataset", "-d", help="NAME or KIND:PATH."),
    quick: bool = typer.Option(False, "--quick", help="Use the quick size of simulated worlds."),
    dataset_option: Optional[list[str]] = typer.Option(None, "--dataset-option",
                                                       help="KEY=VALUE for the dataset (e.g. traversals=40); "
                                                            "repeatable."),
    config: Optional[Path] = typer.Option(None, "--config", "-c",
                                          help="YAML mapping method name -> config overrides "
                                               "(e.g. fewer epochs: scaling needs time and storage, not accuracy)."),
    queries: int = typer.Option(10, "--queries", min=1, help="Query scans timed at each size."),
    repeats: int = typer.Option(3, "--repeats", min=1, help="Timed passes over the query scans."),
    seed: int = typer.Option(0, "--seed", help="Seed of the dataset and of every fit."),
    threads: Optional[int] = typer.Option(None, "--threads", min=1, show_default="all cores",
                                          help="Threads for every method."),
    out: Optional[Path] = typer.Option(None, "--out", "-o", help="Output folder (default runs/scale-<time>)."),
    progress: bool = typer.Option(True, "--progress/--no-progress",
                                  help="Progress bars on a terminal, a line every 30 s otherwise; --no-progress: none."),
) -> None:
    """Fit methods on maps of growing size; report how query time and storage grow (O(1) vs O(n))."""
    from locbench.config import load_yaml
    from locbench.registry import DatasetOptions
    from locbench.studies.scale import ScaleOptions, run_scaling_study, scale_markdown, write_scale_outputs

    names = [m.strip() for m in methods.split(",") if m.strip()]
    if not names:
        raise ConfigError("--methods: give at least one method name, e.g. --methods pointloc,vlad")
    options = ScaleOptions(sizes=_parse_sizes(sizes), queries=queries, repeats=repeats, seed=seed, threads=threads)
    method_configs = load_yaml(config) if config else {}
    if any(not isinstance(v, dict) for v in method_configs.values()):
        raise ConfigError(f"{config}: expected a mapping of method name -> config overrides")
    from locbench.plugins import get_registry

    registry = get_registry()
    for name in names:  # unknown names fail before any data is generated
        registry.localizer(name)
    if threads is not None:
        from locbench.runner import apply_threads

        apply_threads(threads)
    data = registry.open_dataset(dataset, DatasetOptions(size="quick" if quick else "default", seed=seed,
                                                         progress=progress, params=_parse_options(dataset_option)))
    result = run_scaling_study(data, names, registry, options=options, method_configs=method_configs,
                               echo=lambda msg: typer.echo(msg, err=True))
    out_dir = out or Path("runs") / f"scale-{datetime.now().strftime('%Y%m%d-%H%M%S')}"
    paths = write_scale_outputs(result, out_dir)
    typer.echo(scale_markdown(result))
    typer.echo(f"written: {', '.join(str(p) for p in paths.values())}")


def register(app: typer.Typer) -> None:
    """Add `scale` to the main `locbench` app."""
    app.command("scale")(scale_command)
