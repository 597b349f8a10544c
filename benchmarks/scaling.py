"""The O(1)-vs-O(n) scaling study as a benchmark: fits each method on maps of growing size and
prints scale.json (query latency and storage per size, log-log slopes, complexity verdicts).

Learned methods are fitted with a short training budget (`FAST_FIT`, applied only to the config
keys a method has): the study measures time and storage against map size, not accuracy.
Maps larger than the quick town's map split are extended with tiled copies (see
locbench/studies/scale.py); pass `--dataset-option traversals=N` for real extra drives instead.

Usage: nice .venv/bin/python benchmarks/scaling.py [--methods mean-pose,scancontext,vlad]
       [--sizes 250,500,1000,2000] [--queries 8] [--repeats 3] [--out runs/scale-bench]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "plugins"))

# Short training budgets: only the keys a method's config model declares are used.
FAST_FIT = {"max_steps": 20, "max_train_seconds": 20.0, "epochs": 1, "max_epochs": 1,
            "train_points": 512, "embed_batch_size": 32}
# Per-method extras for the fast study (retrieval: fewer points per scan keeps embedding 2000 map
# scans within minutes on 2 cores; the database grows the same way).
FAST_FIT_METHOD = {"vlad": {"num_points": 1024}, "pointloc": {"max_train_scans": 64}}
DEFAULT_METHODS = ("mean-pose", "scancontext", "vlad", "pointloc", "scr")


def fast_configs(registry, methods: list[str]) -> dict[str, dict]:
    configs = {}
    for name in methods:
        fields = registry.localizer(name).config_model.model_fields
        wanted = {**FAST_FIT, **FAST_FIT_METHOD.get(name, {})}
        configs[name] = {k: v for k, v in wanted.items() if k in fields}
    return configs


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default=None, help="comma-separated; default: those of "
                        f"{','.join(DEFAULT_METHODS)} that are registered")
    parser.add_argument("--sizes", default="250,500,1000,2000")
    parser.add_argument("--dataset", default="synthetic-town")
    parser.add_argument("--size", default="quick", choices=("quick", "default"))
    parser.add_argument("--dataset-option", action="append", default=[], help="KEY=VALUE")
    parser.add_argument("--queries", type=int, default=8)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--full-fit", action="store_true", help="use the methods' own training budgets")
    parser.add_argument("--out", type=Path, default=None, help="also write scale.json/md/png here")
    args = parser.parse_args(argv)

    import yaml

    from locbench.plugins import get_registry
    from locbench.registry import DatasetOptions
    from locbench.studies.scale import ScaleOptions, run_scaling_study, write_scale_outputs

    registry = get_registry()
    methods = ([m.strip() for m in args.methods.split(",") if m.strip()] if args.methods
               else [m for m in DEFAULT_METHODS if m in registry.localizers])
    params = {}
    for item in args.dataset_option:
        key, _, value = item.partition("=")
        params[key] = yaml.safe_load(value)
    dataset = registry.open_dataset(args.dataset, DatasetOptions(size=args.size, progress=False, params=params))
    threads = int(os.environ.get("LOCBENCH_BENCH_THREADS", "0")) or None
    options = ScaleOptions(sizes=tuple(int(s) for s in args.sizes.split(",")), queries=args.queries,
                           repeats=args.repeats, threads=threads)
    configs = {} if args.full_fit else fast_configs(registry, methods)
    result = run_scaling_study(dataset, methods, registry, options=options, method_configs=configs,
                               echo=lambda msg: print(msg, file=sys.stderr, flush=True))
    result["method_configs"] = configs
    if args.out is not None:
        write_scale_outputs(result, args.out)
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
