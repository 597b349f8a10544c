"""Export a locbench dataset's map and validation splits as npz for `python -m pointloc.train`
(e.g. distributed training under torchrun, outside `locbench run`).

    python -m locbench_pointloc.export synthetic-town --size default --out data/town \\
        [--pool-points 16384]
    torchrun --nproc_per_node 2 -m pointloc.train --train data/town/train.npz \\
        --val data/town/val.npz --out runs/pointloc-town --config configs/localizers/pointloc.yaml

The trained `model.pt` is what the `pointloc` localizer's save() writes and load() reads: copy it
into a folder and `load()` that folder. Never exports the query split.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from locbench.plugins import get_registry
from locbench.registry import DatasetOptions
from locbench_pointloc.localizer import collect_scans


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m locbench_pointloc.export", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", help="dataset selector, e.g. synthetic-town or kitti:/data/kitti")
    parser.add_argument("--size", default="default", choices=["quick", "default"])
    parser.add_argument("--out", required=True, type=Path)
    parser.add_argument("--pool-points", type=int, default=16384,
                        help="points kept per scan (training resamples num_points from them)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    dataset = get_registry().open_dataset(args.dataset, DatasetOptions(size=args.size, seed=args.seed))
    args.out.mkdir(parents=True, exist_ok=True)
    for role, name in (("map", "train"), ("validation", "val")):
        scans = collect_scans(dataset.split(role), args.pool_points, args.seed)
        if scans is not None:
            scans.save_npz(args.out / f"{name}.npz")
            print(f"{args.out / f'{name}.npz'}: {len(scans)} scans")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
