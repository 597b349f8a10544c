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
        self._records: dict[tuple[str, str], list[FrameRecord]] = {}
        self._stats: dict[tuple[str, str, bool], dict] = {}

    def add(self, method: str, sequence: str) -> None:
        """A (method, sequence) just written: its records are read back once (the statistics are
        those of the stored values, so a resumed run gives the same results to the last bit)."""
        self._records[(method, sequence)] = self.folder.read_sequence(method, sequence)
        for key in [k for k in self._stats if k[:2] == (method, sequence)]:
            del self._stats[key]

    def records(self, method: str, sequence: str) -> list[FrameRecord]:
        if (method, sequence) not in self._records:
            self._records[(method, sequence)] = self.folder.read_sequence(method, sequence)
        return self._records[(method, sequence)]

    def sequence_stats(self, method: str, sequence: str, sequential: bool) -> dict:
        key = (method, sequence, sequential)
        if key not in self._stats:
            self._stats[key] = stats_from_records(self.records(method, sequence), config=self.config,
                                                  environment=self.environment, sequential=sequential,
                                                  map_positions=self.map_positions, recall_radius_m=self.radius)
        return self._stats[key]

    def method_results(self, entry: MethodEntry) -> dict | None:
        record = self.folder.read_method(entry.name)
        if record is None:
            return None
        sequential = bool(record.get("sequential"))
        done = [s.name for s in self.queries if self.folder.has_sequence(entry.name, s.name)]
        sequences = {name: self.sequence_stats(entry.name, name, sequential) for name in done}
        all_records = [r for name in done for r in self.records(entry.name, name)]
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
            "environment": self.environment,
            "map_frames": int(sum(len(s) for s in self.dataset.split("map"))),
            "query_sequences": [s.name for s in self.queries],
            "alignment": self.config.align,
            "methods": methods,
        }

    def write(self) -> dict:
        """Write results.json; returns what it holds (with its schema_version)."""
        self.folder.write_results(self.build())
        return self.folder.read_results()
