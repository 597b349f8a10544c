"""Split overrides for any dataset (what `--map a,b --val c --query d,e --query-every K` does)."""

from __future__ import annotations

from dataclasses import replace
from typing import Iterable

import numpy as np

from locbench.errors import DatasetError
from locbench.types import Dataset, Splits


def _check(dataset: Dataset, names: Iterable[str], role: str) -> tuple[str, ...]:
    names = tuple(names)
    unknown = [n for n in names if n not in dataset.sequences]
    if unknown:
        raise DatasetError(f"dataset {dataset.name!r}: unknown {role} sequence(s) {', '.join(map(repr, unknown))}; "
                           f"valid sequences: {', '.join(dataset.sequences)}")
    return names


def apply_split_overrides(dataset: Dataset, *, map: Iterable[str] | None = None,
                          validation: Iterable[str] | None = None, query: Iterable[str] | None = None,
                          query_every: int | None = None) -> Dataset:
    """A new Dataset with some roles replaced (None keeps the dataset's own).

    With `query_every=K`, every K-th frame (indices 0, K, 2K, ...) of each map sequence becomes a
    query sequence "<name>/query" and the other frames the map sequence "<name>/map" (views, no
    copies); `query` must then be None (the query is carved out of the map)."""
    splits = dataset.splits
    new_map = _check(dataset, map, "map") if map is not None else splits.map
    new_val = _check(dataset, validation, "validation") if validation is not None else splits.validation
    new_query = _check(dataset, query, "query") if query is not None else splits.query
    sequences = dict(dataset.sequences)
    if query_every is not None:
        if query is not None:
            raise DatasetError("give either query sequences or query_every, not both")
        k = int(query_every)
        if k < 2:
            raise DatasetError(f"query_every must be at least 2 (got {query_every})")
        maps, queries = [], []
        for name in new_map:
            seq = dataset.sequences[name]
            if len(seq) < 2:
                raise DatasetError(f"sequence {name!r} has {len(seq)} frame(s): too few to split")
            every = np.arange(len(seq))
            is_query = every % k == 0
            sequences[f"{name}/map"] = seq.subset(every[~is_query], f"{name}/map")
            sequences[f"{name}/query"] = seq.subset(every[is_query], f"{name}/query")
            maps.append(f"{name}/map")
            queries.append(f"{name}/query")
        new_map, new_query = tuple(maps), tuple(queries)
    if not new_map:
        raise DatasetError(f"dataset {dataset.name!r}: the map split would be empty")
    metadata = dict(dataset.metadata)
    metadata["split_overrides"] = {"map": list(new_map), "validation": list(new_val),
                                   "query": list(new_query), "query_every": query_every}
    return replace(dataset, sequences=sequences, splits=Splits(new_map, new_val, new_query),
                   metadata=metadata)
