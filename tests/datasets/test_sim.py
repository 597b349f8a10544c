"""Simulated worlds: structure, ground-truth consistency, determinism and the disk cache."""

from pathlib import Path

import numpy as np
import pytest

from locbench.errors import ConfigError
from locbench.sim.worlds import open_world, world_folder

TINY_TOWN = {"traversals": 2, "route_length_m": 25.0, "azimuth_steps": 180}


def _world_points(frame) -> np.ndarray:
    return frame.pose.transform_points(frame.points[:, :3])


def test_town_quick_structure(quick_town):
    ds = quick_town
    assert ds.splits.map == ("full1", "full2", "full3", "full4")
    assert ds.splits.validation == ("full5",)
    assert ds.splits.query == ("full6", "full7", "full8", "full9")
    assert ds.metadata["environment"] == "outdoor"
    assert ds.metadata["recall_radius_m"] == 25.0
    assert ds.metadata["positive_radius_m"] == 10.0 and ds.metadata["negative_radius_m"] == 25.0
    assert "HDL-32E" in ds.metadata["sensor"]
    for seq in ds.sequences.values():
        assert seq.metadata["environment"] == "outdoor"
        assert len(seq) >= 25
        assert np.all(np.diff(seq.frame_timestamps) > 0)
        heights = seq.frame_poses[:, 2, 3]
        assert np.all((heights > 1.6) & (heights < 2.0))
    frame = ds.sequences["full1"][0]
    assert frame.points.dtype == np.float32 and frame.points.shape[1] == 4
    assert frame.points.shape[0] > 5000
    assert np.all((frame.points[:, 3] >= 0) & (frame.points[:, 3] <= 1))


def test_town_traversals_differ_like_days(quick_town):
    meta = {n: s.metadata for n, s in quick_town.sequences.items()}
    offsets = {round(m["lane_offset_m"], 3) for m in meta.values()}
    assert len(offsets) == 9
    assert meta["full8"]["weather"] and meta["full9"]["weather"] and not meta["full1"]["weather"]
    assert meta["full9"]["dropout"] > meta["full1"]["dropout"]
    clear = np.mean([len(quick_town.sequences["full6"][i].points) for i in range(5)])
    rainy = np.mean([len(quick_town.sequences["full9"][i].points) for i in range(5)])
    assert rainy < 0.9 * clear
    # consecutive scans are 1-2 m of travel at the 10 Hz sensor, 3 frames apart in the quick size
    steps = np.linalg.norm(np.diff(quick_town.sequences["full1"].frame_poses[:, :3, 3], axis=0), axis=1)
    assert 3.0 < np.median(steps) < 6.0


def test_town_ground_truth_puts_the_road_at_zero(quick_town):
    frame = quick_town.sequences["full3"][10]
    world = _world_points(frame)
    near = np.linalg.norm(frame.points[:, :2], axis=1) < 4.0  # the lowest beams hit the road
    assert near.sum() > 100
    assert np.median(np.abs(world[near, 2])) < 0.05


def test_room_quick_structure(quick_room):
    ds = quick_room
    assert len(ds.sequences) == 18
    assert ds.splits.map == ("seq-03", "seq-12", "seq-15", "seq-16")
    assert ds.splits.query == ("seq-05", "seq-06", "seq-07", "seq-14")
    assert ds.splits.validation == ("seq-13",)
    assert ds.metadata["environment"] == "indoor"
    assert ds.metadata["recall_radius_m"] == pytest.approx(1.0)
    persons = {n: s.metadata["persons"] for n, s in ds.sequences.items()}
    assert persons["seq-01"] == 0 and persons["seq-11"] == 1 and persons["seq-17"] == 2
    seq = ds.sequences["seq-05"]
    world = _world_points(seq[3])
    assert np.all(world[:, 0] > -0.3) and np.all(world[:, 0] < 5.3)
    assert np.all(world[:, 1] > -0.3) and np.all(world[:, 1] < 4.3)
    assert np.all(world[:, 2] > -0.1) and np.all(world[:, 2] < 2.75)
    yaw = np.unwrap(np.arctan2(seq.frame_poses[:, 1, 0], seq.frame_poses[:, 0, 0]))
    assert np.ptp(yaw) > np.deg2rad(20)  # the robot turns


def test_generation_is_deterministic(tmp_path):
    a = open_world("synthetic-town", size="quick", seed=3, params=TINY_TOWN, cache_dir=tmp_path / "a")
    b = open_world("synthetic-town", size="quick", seed=3, params=TINY_TOWN, cache_dir=tmp_path / "b")
    c = open_world("synthetic-town", size="quick", seed=4, params=TINY_TOWN, cache_dir=tmp_path / "c")
    for name in a.sequences:
        sa, sb = a.sequences[name], b.sequences[name]
        np.testing.assert_array_equal(sa.frame_poses, sb.frame_poses)
        for i in range(len(sa)):
            np.testing.assert_array_equal(sa[i].points, sb[i].points)
    assert not np.array_equal(a.sequences["full1"][0].points, c.sequences["full1"][0].points)


def test_cache_regenerates_only_when_parameters_change(tmp_path):
    first, made = world_folder("synthetic-town", size="quick", params=TINY_TOWN, cache_dir=tmp_path)
    assert made
    marker = first / "full1" / "000000.bin"
    stamp = marker.stat().st_mtime_ns
    again, made_again = world_folder("synthetic-town", size="quick", params=TINY_TOWN, cache_dir=tmp_path)
    assert again == first and not made_again and marker.stat().st_mtime_ns == stamp
    changed, made_changed = world_folder("synthetic-town", size="quick",
                                         params={**TINY_TOWN, "dropout": 0.1}, cache_dir=tmp_path)
    assert made_changed and changed != first
    leftovers = [p for p in (tmp_path / "sim").iterdir() if p.name.startswith(".")]
    assert leftovers == []


def test_cache_dir_from_environment(tmp_path, monkeypatch):
    from locbench.sim.cache import cache_root

    monkeypatch.setenv("LOCBENCH_CACHE_DIR", str(tmp_path / "env-cache"))
    assert cache_root() == tmp_path / "env-cache"
    assert cache_root(tmp_path / "explicit") == tmp_path / "explicit"


def test_unknown_parameter_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="azimuth_stepz"):
        open_world("synthetic-town", size="quick", params={"azimuth_stepz": 5}, cache_dir=tmp_path)
    with pytest.raises(ConfigError, match="huge"):
        open_world("synthetic-room", size="huge", cache_dir=tmp_path)


def test_failed_generation_leaves_no_folder(tmp_path, monkeypatch):
    import locbench.sim.town as town

    def boom(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(town, "generate_town", boom)
    with pytest.raises(RuntimeError):
        world_folder("synthetic-town", size="quick", params=TINY_TOWN, cache_dir=tmp_path)
    assert list((tmp_path / "sim").iterdir()) == []


def test_plugin_registers_worlds_and_loaders(tmp_path):
    from locbench.plugins import load_plugins
    from locbench.registry import DatasetOptions

    registry = load_plugins(autoload=False).registry
    for name in ("synthetic-town", "synthetic-room"):
        assert registry.dataset(name).takes_path is False
    for name in ("kitti", "oxford", "vreloc", "nclt", "folder"):
        assert registry.dataset(name).takes_path is True
    ds = registry.open_dataset("synthetic-town", DatasetOptions(size="quick", cache_dir=tmp_path,
                                                                progress=False, params=TINY_TOWN))
    assert ds.splits.map == ("full1",) and ds.splits.query == ("full2",)
    assert Path(ds.metadata["cache_folder"]).parent == tmp_path / "sim"


def test_town_query_scan_registers_to_the_nearest_map_scan(quick_town):
    """Ground truth is consistent across traversals: GICP of a query scan against the nearest map
    scan (from identity) agrees with the relative ground-truth pose."""
    import small_gicp

    map_seq, query_seq = quick_town.sequences["full1"], quick_town.sequences["full6"]
    query = query_seq[12]
    j = int(np.argmin(np.linalg.norm(map_seq.frame_poses[:, :3, 3] - query.pose.translation, axis=1)))
    target = map_seq[j]
    gt = target.pose.inverse().matrix @ query.pose.matrix
    result = small_gicp.align(target.points[:, :3].astype(np.float64), query.points[:, :3].astype(np.float64),
                              np.eye(4), registration_type="GICP", downsampling_resolution=0.3,
                              max_correspondence_distance=2.0, num_threads=1, max_iterations=50)
    delta = np.linalg.inv(gt) @ result.T_target_source
    assert np.linalg.norm(delta[:3, 3]) < 0.10
    assert np.rad2deg(np.arccos(np.clip((np.trace(delta[:3, :3]) - 1) / 2, -1, 1))) < 0.5
