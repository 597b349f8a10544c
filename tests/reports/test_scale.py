"""The scaling study with fake localizers and a fake clock (no timed assertions)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from locbench.config import StrictModel
from locbench.errors import LocalizerError, UnknownNameError
from locbench.protocols import Localizer
from locbench.registry import Registry
from locbench.studies.scale import (ScaleOptions, classify_growth, map_of_size, run_scaling_study,
                                    write_scale_outputs)
from locbench.types import Dataset, Pose, Sequence, Splits


class FakeClock:
    def __init__(self):
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


CLOCK = FakeClock()


class FakeConfig(StrictModel):
    weights_bytes: int = 1_000_000


class Regressor(Localizer):
    """Constant storage and constant query time (as a pose regressor)."""

    def fit(self, map_sequences, context):
        self.frames = sum(len(s) for s in map_sequences)

    def localize(self, cloud):
        CLOCK.now += 0.020
        return Pose.identity()

    def storage_bytes(self):
        return self.config.weights_bytes

    def save(self, directory):
        pass

    def load(self, directory):
        pass


class Retrieval(Regressor):
    """A database of 1 KiB per map frame on top of fixed weights; query time linear in frames."""

    def fit(self, map_sequences, context):
        self.positions = np.concatenate([s.frame_poses[:, :3, 3] for s in map_sequences])
        for s in map_sequences:  # touch every scan, as a descriptor database would
            s[0]

    def localize(self, cloud):
        CLOCK.now += 0.002 + 1e-5 * len(self.positions)
        if len(cloud) < 5:
            raise LocalizerError("too few points")
        return Pose.identity()

    def storage_bytes(self):
        return self.config.weights_bytes + 1024 * len(self.positions)


class Broken(Regressor):
    def fit(self, map_sequences, context):
        if sum(len(s) for s in map_sequences) > 100:
            raise MemoryError("map too large")
        super().fit(map_sequences, context)


def make_dataset(map_frames=120) -> Dataset:
    def sequence(name, n, lane):
        poses = np.tile(np.eye(4), (n, 1, 1))
        poses[:, 0, 3] = np.arange(n) * 2.0
        poses[:, 1, 3] = lane
        return Sequence(name, poses, np.arange(n) * 0.1,
                        lambda i: np.random.default_rng(i).normal(size=(50, 3)).astype(np.float32))

    seqs = {"m1": sequence("m1", map_frames // 2, 0.0), "m2": sequence("m2", map_frames // 2, 3.0),
            "q": sequence("q", 30, 1.5)}
    return Dataset("fake", seqs, Splits(map=("m1", "m2"), query=("q",)))


@pytest.fixture
def registry():
    r = Registry()
    r.add_localizer("regressor", Regressor, FakeConfig)
    r.add_localizer("retrieval", Retrieval, FakeConfig)
    r.add_localizer("broken", Broken, FakeConfig)
    return r


def test_classify_growth_rules():
    sizes = [250, 500, 1000, 2000, 4000]
    assert classify_growth(sizes, [20.0] * 5)["complexity"] == "O(1)"
    assert classify_growth(sizes, [3.0 * n for n in sizes])["complexity"] == "O(n)"
    assert classify_growth(sizes, [float(n) ** 2 for n in sizes])["complexity"] == "superlinear"
    assert classify_growth(sizes, [np.log(n) for n in sizes])["complexity"] == "O(log n)"
    affine = classify_growth(sizes, [5e6 + 1024 * n for n in sizes])
    assert affine["complexity"] == "O(n) + constant"
    assert affine["affine"]["per_1000_frames"] == pytest.approx(1024 * 1000)
    assert classify_growth([100], [1.0])["complexity"] == "unknown"


def test_map_of_size_extends_with_tiled_copies():
    dataset = make_dataset(120)
    seqs, source = map_of_size(dataset, 300)
    assert sum(len(s) for s in seqs) == 300
    assert source == {"dataset_frames": 120, "tiled_frames": 180}
    positions = np.concatenate([s.frame_poses[:, :3, 3] for s in seqs])
    assert len(np.unique(positions.round(6), axis=0)) == 300  # tiles are moved, not stacked
    first = dataset.split("map")[0]
    assert not np.array_equal(seqs[2][0].points, first[0].points)  # noisy copy of the same scan
    assert np.abs(seqs[2][0].points - first[0].points).max() < 0.1
    small, source = map_of_size(dataset, 70)
    assert [len(s) for s in small] == [60, 10] and source["tiled_frames"] == 0


def test_study_finds_flat_regressor_and_linear_retrieval(registry, tmp_path):
    result = run_scaling_study(make_dataset(), ["regressor", "retrieval", "broken"], registry,
                               options=ScaleOptions(sizes=(50, 100, 200, 400), queries=5, repeats=2),
                               clock=CLOCK)
    regressor, retrieval, broken = (result["methods"][n] for n in ("regressor", "retrieval", "broken"))
    assert regressor["latency"]["complexity"] == "O(1)" and regressor["storage"]["complexity"] == "O(1)"
    assert retrieval["storage"]["complexity"] == "O(n) + constant"
    assert retrieval["latency"]["complexity"] in ("O(n)", "O(n) + constant")
    assert [p["status"] for p in broken["points"]] == ["ok", "ok", "failed", "failed"]
    assert "map too large" in broken["points"][2]["error"]
    assert result["map_source"]["400"] == {"dataset_frames": 120, "tiled_frames": 280}
    assert result["calibration"]["seconds"] > 0
    paths = write_scale_outputs(result, tmp_path / "scale")
    stored = json.loads(paths["json"].read_text())["methods"]["retrieval"]["storage"]
    assert 0 < stored["slope"] < 0.75 and stored["affine"]["per_1000_frames"] == pytest.approx(1024 * 1000)
    assert paths["plot"].read_bytes()[:4] == b"\x89PNG"
    assert "O(n) + constant" in paths["markdown"].read_text()


def test_unknown_method_fails_before_any_fit(registry):
    with pytest.raises(UnknownNameError):
        run_scaling_study(make_dataset(), ["regressor", "nope"], registry, clock=CLOCK)


def test_noisy_flat_latency_is_not_called_growth():
    sizes = [250, 500, 1000, 2000]
    noisy = classify_growth(sizes, [116.7, 127.3, 88.9, 170.9])  # measured icp medians, shared CPU
    assert noisy["complexity"] == "O(1)" and noisy["slope_stderr"] > 0.05
    assert classify_growth(sizes, [10.0, 10.9, 11.8, 12.8])["complexity"] == "O(log n)"


def test_exact_linear_growth_on_large_weights_is_found():
    sizes = [250, 500, 1000, 2000]
    vlad_like = classify_growth(sizes, [72_000_000 + 1024 * n for n in sizes])  # weights + database
    assert vlad_like["complexity"] == "O(n) + constant" and vlad_like["slope"] < 0.1
    flat = classify_growth(sizes, [72_000_000] * 4)
    assert flat["complexity"] == "O(1)"
