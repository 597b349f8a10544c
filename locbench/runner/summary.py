"""Statistics of a run: per-(method, sequence) and per-method figures from the frame records,
assembled into results.json.

`ResultsBuilder` keeps each (method, sequence)'s records and statistics once computed, so writing
results.json after a sequence costs that sequence's statistics, not a re-read of every CSV (on
resume, finished pairs are read from their CSV once)."""

from __future__ import annotations

from typing import Any

import numpy as np

from locbench.environments import recall_radius_m
from locbench.metrics import place_recognition_recall, sequence_stats
from locbench.results import FrameRecord, RunFolder, read_json
from locbench.runner.config import MethodEntry, RunConfig
from locbench.types import Dataset, Sequence

def recall_radius(dataset: Dataset) -> float:
    """The place-recognition radius of a dataset (m): its metadata's, else by environment."""
    return recall_radius_m(dataset.metadata, dataset.environment)


def stats_from_records(records: list[FrameRecord], *, config: RunConfig, environment: str, sequential: bool,
                       map_positions: np.ndarray | None, recall_radius_m: float) -> dict:
    ok = np.array([r.ok and r.est is not None and r.gt is not None for r in records], dtype=bool)
    eye = np.eye(4)
    est = np.array([r.est if r.est is not None else eye for r in records]).reshape(-1, 4, 4)
    gt = np.array([r.gt if r.gt is not None else eye for r in records]).reshape(-1, 4, 4)
    if config.align == "se3" and ok.sum() >= 3:
        from locbench.metrics import umeyama_alignment

        align, _ = umeyama_alignment(est[ok, :3, 3], gt[ok, :3, 3])
        est = align @ est
    rpe = None
    if sequential:
        rpe = config.rpe_distances_m or ([10.0, 50.0, 100.0] if environment == "outdoor" else [0.5, 1.0, 2.0])
    stats = sequence_stats(estimated=est, ground_truth=gt, succeeded=ok,
                           latencies_ms=np.array([r.latency_ms for r in records]),
                           reasons=[r.reason.split(":")[0] for r in records],
                           thresholds=[tuple(t) for t in config.recall_thresholds], rpe_distances_m=rpe)
    if map_positions is not None and any(r.candidates is not None for r in records):
        stats["place_recognition"] = place_recognition_recall(
            [r.candidates if r.ok else None for r in records], gt[:, :3, 3], map_positions, recall_radius_m)
    return stats


def mean_rpe(per_sequence: list[dict | None]) -> dict:
    out: dict[str, dict[str, list[float]]] = {}
    for rpe in per_sequence:
        for key, value in (rpe or {}).items():
            out.setdefault(key, {"translation_pct": [], "rotation_deg_per_m": []})
            for k in ("translation_pct", "rotation_deg_per_m"):
                if value.get(k) is not None:
                    out[key][k].append(value[k])
    return {key: {k: (float(np.mean(v)) if v else None) for k, v in vals.items()} for key, vals in out.items()}


def aggregate_seeds(per_seed: dict[int, dict], sequences: list[str]) -> dict:
    """A method's results over several seeds: `seeds.<s>` holds each seed's own results, `summary`
    and `sequences` the mean across seeds with a 95 % interval (`locbench.stats`); the method is
    ok only when every seed is."""
    from locbench.stats import aggregate_seed_summaries

    first = per_seed[min(per_seed)]
    ok = [s for s, r in per_seed.items() if r["status"] == "ok"]
    statuses = {r["status"] for r in per_seed.values()}
    status = "ok" if statuses == {"ok"} else ("failed" if "failed" in statuses else "incomplete")
    errors = [f"seed {s}: {r['error']}" for s, r in per_seed.items() if r.get("error")]
    summary = aggregate_seed_summaries({s: per_seed[s]["summary"] for s in ok}) if ok else {}
    by_sequence = {}
    for name in sequences:
        stats = {s: per_seed[s]["sequences"][name] for s in ok if name in per_seed[s]["sequences"]}
        if stats:
            by_sequence[name] = aggregate_seed_summaries(stats)
    numeric = ("storage_bytes", "fit_seconds", "peak_rss_bytes")
    means = {k: (float(np.mean(vals)) if (vals := [r[k] for r in per_seed.values() if r.get(k) is not None])
                 else None) for k in numeric}
    return {**{k: v for k, v in first.items() if k not in ("summary", "sequences", "seeds", "seed", "status",
                                                            "error", "fit_cached", "fit_key", *numeric)},
            **means, "fit_cached": all(bool(r.get("fit_cached")) for r in per_seed.values()),
            "status": status, "error": "; ".join(errors) or None, "seeds_run": sorted(per_seed),
            "summary": summary, "sequences": by_sequence,
            "seeds": {str(s): r for s, r in sorted(per_seed.items())}}


def failed_share(summary: dict) -> float:
    frames = int(summary.get("frames") or 0)
    return (int(summary.get("failed_frames") or 0) / frames) if frames else 0.0


class ResultsBuilder:
    """Builds results.json of one run from its folder, caching what it has computed."""

    def __init__(self, folder: RunFolder, config: RunConfig, dataset: Dataset, queries: list[Sequence],
                 entries: list[MethodEntry]):
        self.folder = folder
        self.config = config
        self.dataset = dataset
        self.queries = queries
        self.entries = entries
        self.environment = dataset.environment
        self.radius = recall_radius(dataset)
        self.map_positions = np.concatenate(
            [s.frame_poses[:, :3, 3] for s in dataset.split("map") if s.poses is not None] or [np.zeros((0, 3))])
        self.dataset_fingerprint: str | None = None  # of all splits' content, when the run computed it
        self._records: dict[tuple[str, str, int | None], list[FrameRecord]] = {}
        self._stats: dict[tuple[str, str, int | None, bool], dict] = {}

    def add(self, method: str, sequence: str, seed: int | None = None) -> None:
        """A (method, sequence[, seed]) just written: its records are read back once (the
        statistics are those of the stored values, so a resumed run gives the same results to the
        last bit)."""
        self._records[(method, sequence, seed)] = self.folder.read_sequence(method, sequence, seed)
        for key in [k for k in self._stats if k[:3] == (method, sequence, seed)]:
            del self._stats[key]

    def records(self, method: str, sequence: str, seed: int | None = None) -> list[FrameRecord]:
        if (method, sequence, seed) not in self._records:
            self._records[(method, sequence, seed)] = self.folder.read_sequence(method, sequence, seed)
        return self._records[(method, sequence, seed)]

    def sequence_stats(self, method: str, sequence: str, sequential: bool, seed: int | None = None) -> dict:
        key = (method, sequence, seed, sequential)
        if key not in self._stats:
            self._stats[key] = stats_from_records(self.records(method, sequence, seed), config=self.config,
                                                  environment=self.environment, sequential=sequential,
                                                  map_positions=self.map_positions, recall_radius_m=self.radius)
        return self._stats[key]

    def unit_results(self, entry: MethodEntry, seed: int | None) -> dict | None:
        """One method's (one seed's) record, statistics per sequence and summary."""
        record = self.folder.read_method(entry.name, seed)
        if record is None:
            return None
        sequential = bool(record.get("sequential"))
        done = [s.name for s in self.queries if self.folder.has_sequence(entry.name, s.name, seed)]
        sequences = {name: self.sequence_stats(entry.name, name, sequential, seed) for name in done}
        all_records = [r for name in done for r in self.records(entry.name, name, seed)]
        summary = stats_from_records(all_records, config=self.config, environment=self.environment,
                                     sequential=False, map_positions=self.map_positions,
                                     recall_radius_m=self.radius)
        if sequential and sequences:
            summary["rpe"] = mean_rpe([s.get("rpe") for s in sequences.values()])
        status = record.get("status", "failed")
        if status == "ok" and len(sequences) < len(self.queries):
            status = "incomplete"
        return {**{k: v for k, v in record.items() if k != "status"}, "status": status,
                "summary": summary, "sequences": sequences}

    def method_results(self, entry: MethodEntry) -> dict | None:
        units = self.config.seed_units
        if units == [None]:
            return self.unit_results(entry, None)
        per_seed = {seed: r for seed in units if (r := self.unit_results(entry, seed)) is not None}
        if not per_seed:
            return None
        return aggregate_seeds(per_seed, [q.name for q in self.queries])

    def build(self) -> dict:
        methods: dict[str, Any] = {}
        for entry in self.entries:
            result = self.method_results(entry)
            if result is not None:
                methods[entry.name] = result
        manifest_path = self.folder.root / "manifest.json"
        return {
            "name": self.config.name,
            "created": read_json(manifest_path).get("created") if manifest_path.is_file() else None,
            "dataset": self.dataset.name,
            "dataset_fingerprint": self.dataset_fingerprint,
            "environment": self.environment,
            "map_frames": int(sum(len(s) for s in self.dataset.split("map"))),
            "query_sequences": [s.name for s in self.queries],
            "alignment": self.config.align,
            "seeds": self.config.fit_seeds,
            "methods": methods,
        }

    def write(self) -> None:
        """Write results.json (after each sequence and at the end of the run)."""
        self.folder.write_results(self.build())
