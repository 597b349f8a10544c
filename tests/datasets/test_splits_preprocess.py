"""Split overrides and the preprocessing steps."""

import numpy as np
import pytest

from locbench.datasets.preprocess import (DropNonFinite, FarthestPointSample, Pipeline, RandomSample,
                                          RangeCrop, VoxelDownsample, farthest_point_sample,
                                          random_sample, range_crop, voxel_downsample)
from locbench.datasets.splits import apply_split_overrides
from locbench.errors import DatasetError, InvalidInputError
from locbench.types import Dataset, Sequence, Splits


def _dataset(n_frames=10):
    def seq(name):
        poses = np.tile(np.eye(4), (n_frames, 1, 1))
        poses[:, 0, 3] = np.arange(n_frames)
        return Sequence(name, poses, np.arange(n_frames) * 0.1,
                        lambda j: np.full((5, 3), j, np.float32), {"environment": "outdoor"})
    return Dataset("d", {n: seq(n) for n in ("a", "b", "c")}, Splits(("a",), (), ("b",)))


def test_override_roles():
    ds = apply_split_overrides(_dataset(), map=["b", "c"], validation=["a"], query=["a"])
    assert ds.splits == Splits(("b", "c"), ("a",), ("a",))
    kept = apply_split_overrides(_dataset(), validation=["c"])
    assert kept.splits == Splits(("a",), ("c",), ("b",))


def test_unknown_sequence_lists_valid_ones():
    with pytest.raises(DatasetError, match=r"unknown query sequence\(s\) 'zz'; valid sequences: a, b, c"):
        apply_split_overrides(_dataset(), query=["zz"])


def test_query_every_carves_views_out_of_the_map():
    ds = apply_split_overrides(_dataset(), map=["a", "c"], query_every=3)
    assert ds.splits.map == ("a/map", "c/map") and ds.splits.query == ("a/query", "c/query")
    q, m = ds.sequences["a/query"], ds.sequences["a/map"]
    np.testing.assert_array_equal(q.frame_poses[:, 0, 3], [0, 3, 6, 9])
    np.testing.assert_array_equal(m.frame_poses[:, 0, 3], [1, 2, 4, 5, 7, 8])
    assert q[1].points[0, 0] == 3 and q.environment == "outdoor"
    with pytest.raises(DatasetError, match="either query sequences or query_every"):
        apply_split_overrides(_dataset(), query=["b"], query_every=2)
    with pytest.raises(DatasetError, match="at least 2"):
        apply_split_overrides(_dataset(), query_every=1)


def test_overrides_are_recorded_and_leave_the_original_untouched():
    original = _dataset()
    original.metadata["environment"] = "outdoor"
    ds = apply_split_overrides(original, map=["a"], validation=["c"], query_every=2)
    assert ds.metadata["split_overrides"] == {"map": ["a/map"], "validation": ["c"], "query": ["a/query"],
                                              "query_every": 2}
    assert ds.metadata["environment"] == "outdoor" and ds.name == "d"
    assert original.splits == Splits(("a",), (), ("b",)) and "split_overrides" not in original.metadata
    assert set(original.sequences) == {"a", "b", "c"} and {"a/map", "a/query", "b", "c"} <= set(ds.sequences)
    np.testing.assert_array_equal(ds.sequences["a/query"].frame_poses[:, 0, 3], [0, 2, 4, 6, 8])
    # the views carry their own names (results, fingerprints and the fit cache key use them)
    assert ds.sequences["a/map"].name == "a/map" and ds.sequences["a/query"].name == "a/query"
    plain = apply_split_overrides(original, query=["c"])
    assert plain.metadata["split_overrides"] == {"map": ["a"], "validation": [], "query": ["c"], "query_every": None}


@pytest.mark.parametrize("role, key", [("map", "map"), ("validation", "validation"), ("query", "query")])
def test_every_role_names_its_unknown_sequences(role, key):
    with pytest.raises(DatasetError, match=rf"^dataset 'd': unknown {role} sequence\(s\) 'x', 'y'; "
                                           r"valid sequences: a, b, c$"):
        apply_split_overrides(_dataset(), **{key: ["a", "x", "y"]})


def test_too_short_or_empty_maps_are_refused():
    two = apply_split_overrides(_dataset(n_frames=2), query_every=2)
    assert len(two.sequences["a/query"]) == 1 and len(two.sequences["a/map"]) == 1
    with pytest.raises(DatasetError, match=r"^sequence 'a' has 1 frame\(s\): too few to split$"):
        apply_split_overrides(_dataset(n_frames=1), query_every=2)
    with pytest.raises(DatasetError, match=r"^dataset 'd': the map split would be empty$"):
        apply_split_overrides(_dataset(), map=[])
    with pytest.raises(DatasetError, match=r"^query_every must be at least 2 \(got 1\)$"):
        apply_split_overrides(_dataset(), query_every=1)
    with pytest.raises(DatasetError, match=r"^give either query sequences or query_every, not both$"):
        apply_split_overrides(_dataset(), query=["b"], query_every=2)


def test_range_crop_and_non_finite():
    pts = np.array([[1, 0, 0], [0, 5, 0], [np.nan, 0, 0], [0, 0, 20]], np.float32)
    assert len(DropNonFinite()(pts, None)) == 3
    np.testing.assert_array_equal(range_crop(pts[[0, 1, 3]], 2.0, 10.0), [[0, 5, 0]])


def test_voxel_downsample_means_per_voxel():
    pts = np.array([[0.1, 0.1, 0.1, 1.0], [0.3, 0.3, 0.3, 3.0], [1.5, 0.1, 0.1, 5.0]], np.float32)
    out = voxel_downsample(pts, 1.0)
    np.testing.assert_allclose(out, [[0.2, 0.2, 0.2, 2.0], [1.5, 0.1, 0.1, 5.0]], atol=1e-6)
    with pytest.raises(InvalidInputError):
        voxel_downsample(pts, 0.0)


def test_random_sample_replaces_only_when_short():
    rng = np.random.default_rng(0)
    pts = np.arange(30, dtype=np.float32).reshape(10, 3)
    many = random_sample(pts, 6, rng)
    assert len(np.unique(many[:, 0])) == 6
    few = random_sample(pts, 25, rng)
    assert len(few) == 25 and set(np.unique(few[:, 0])) == set(pts[:, 0])


def test_farthest_point_sampling_spreads_points():
    rng = np.random.default_rng(1)
    cluster = rng.normal(0, 0.01, (100, 3))
    far = np.array([[10.0, 0, 0], [0, 10.0, 0]])
    pts = np.vstack([cluster, far]).astype(np.float32)
    out = farthest_point_sample(pts, 3)
    assert {tuple(p) for p in out[1:].round(3)} == {(10.0, 0, 0), (0, 10.0, 0)}


def test_pipeline_records_steps_and_round_trips():
    p = Pipeline([RangeCrop(max_m=50.0), DropNonFinite(), VoxelDownsample(0.5), RandomSample(64)])
    pts = np.random.default_rng(2).uniform(-30, 30, (2000, 4)).astype(np.float32)
    a = p(pts, np.random.default_rng(3))
    b = Pipeline.from_description(p.describe())(pts, np.random.default_rng(3))
    assert a.shape == (64, 4) and a.dtype == np.float32
    np.testing.assert_array_equal(a, b)
    assert p.describe()[0] == {"step": "range_crop", "min_m": 0.0, "max_m": 50.0}
    assert [d["step"] for d in p.describe()] == ["range_crop", "drop_non_finite", "voxel_downsample",
                                                 "random_sample"]
    with pytest.raises(InvalidInputError, match="no points left"):
        Pipeline([RangeCrop(max_m=0.001)])(pts)
    assert FarthestPointSample(8)(pts, np.random.default_rng(0)).shape == (8, 4)
