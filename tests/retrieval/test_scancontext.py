import logging
import math

import numpy as np
import pytest

from locbench.errors import InvalidInputError, LocalizerError
from locbench.geometry import yaw_rotation
from locbench.protocols import FitContext
from locbench.types import PointCloud, Pose
from locbench_retrieval.common import required_candidate_count
from locbench_retrieval.config import ScanContextConfig
from locbench_retrieval.scancontext import (ScanContextLocalizer, best_shift, scan_context,
                                            shift_distances)

from .world import loop_poses, make_sequence, make_world, scan

MAP_FRAMES = 120  # 2 pi 60 m / 120 = 3.1 m spacing
SPACING_M = 2 * math.pi * 60.0 / MAP_FRAMES


@pytest.fixture(scope="module")
def world():
    return make_world(seed=0)


@pytest.fixture(scope="module")
def fitted(world, tmp_path_factory):
    map_sequences = [make_sequence("map-a", world, loop_poses(MAP_FRAMES), seed=1),
                     make_sequence("map-b", world, loop_poses(MAP_FRAMES, lateral_m=1.0,
                                                              phase=0.02), seed=2)]
    loc = ScanContextLocalizer(ScanContextConfig())
    context = FitContext(work_dir=tmp_path_factory.mktemp("fit"), logger=logging.getLogger("test"))
    loc.fit(map_sequences, context)
    return loc


def _yaw(matrix: np.ndarray) -> float:
    return math.atan2(matrix[1, 0], matrix[0, 0])


def _wrap(angle: float) -> float:
    return (angle + math.pi) % (2 * math.pi) - math.pi


def test_descriptor_grid_and_values():
    points = np.array([[1.0, 0.1, 0.5], [1.0, 0.1, -0.5], [-50.0, 0.0, 3.0], [200.0, 0.0, 9.0]],
                      np.float32)
    grid, inside = scan_context(points, 20, 60, 80.0, 2.0)
    assert grid.shape == (20, 60) and grid.dtype == np.float32 and inside == 3
    assert grid[0, 0] == pytest.approx(2.5)  # highest of the two points in ring 0, sector 0
    assert grid[12, 30] == pytest.approx(5.0)  # 50 m -> ring 12; azimuth pi -> sector 30
    assert np.count_nonzero(grid) == 2  # the 200 m point lies outside the grid


def test_rotating_the_sensor_shifts_columns_and_the_shift_is_the_yaw(world):
    points = scan(world, loop_poses(MAP_FRAMES)[10])
    sectors = 7
    rotated = points @ yaw_rotation(sectors * 2 * math.pi / 60)[:3, :3].T.astype(np.float32)
    base, _ = scan_context(points, 20, 60, 80.0, 2.0)
    turned, _ = scan_context(rotated, 20, 60, 80.0, 2.0)
    # 3 % of points may change sector by float rounding at the sector borders
    assert np.mean(np.isclose(turned, np.roll(base, sectors, axis=1))) > 0.97
    distances = shift_distances(turned, base[None])
    minimum, shift = best_shift(distances, refine=False)
    # query column j matches map column j + n: points turned +7 sectors = sensor turned -7
    assert shift[0] == 60 - sectors and minimum[0] < 0.05


def test_localize_recovers_place_and_yaw_of_offset_queries(fitted, world):
    query_poses = loop_poses(40, lateral_m=0.5, phase=0.05, yaw_noise_deg=25.0, seed=3)
    map_positions = fitted.database.positions
    errors, yaw_errors, place_hits = [], [], 0
    for i, pose in enumerate(query_poses):
        estimate = fitted.localize(PointCloud(scan(world, pose, seed=1000 + i)))
        errors.append(np.linalg.norm(estimate.translation - pose[:3, 3]))
        yaw_errors.append(abs(_wrap(_yaw(estimate.matrix) - _yaw(pose))))
        best = fitted.last_candidates()[0]
        place_hits += np.linalg.norm(map_positions[best.map_index] - pose[:3, 3]) < 2 * SPACING_M
        assert estimate.problem() is None
    assert place_hits / len(query_poses) >= 0.9
    assert np.median(errors) <= SPACING_M
    assert np.degrees(np.median(yaw_errors)) < 3.0  # sectors are 6 deg; refinement splits them


def test_candidates_are_ranked_and_sized_for_recall(fitted, world):
    cloud = PointCloud(scan(world, loop_poses(MAP_FRAMES)[5], seed=77))
    pose = fitted.localize(cloud)
    candidates = fitted.last_candidates()
    assert len(candidates) == required_candidate_count(len(fitted.database)) == 25
    scores = [c.score for c in candidates]
    assert scores == sorted(scores)
    np.testing.assert_allclose(pose.matrix, candidates[0].pose.matrix)
    few = fitted.candidates(cloud, 3)
    assert len(few) == 3 and few[0].map_index == candidates[0].map_index
    diagnostics = fitted.frame_diagnostics()
    assert diagnostics["descriptor_ms"] >= 0 and diagnostics["search_ms"] >= 0


def test_weighted_pose_stays_between_candidates(fitted, world):
    cloud = PointCloud(scan(world, loop_poses(MAP_FRAMES, phase=0.026)[20], seed=5))
    top = fitted.candidates(cloud, 3)
    fitted.config.pose_from = "weighted_topk"
    try:
        pose = fitted.localize(cloud)
    finally:
        fitted.config.pose_from = "top1"
    positions = np.array([c.pose.translation for c in top])
    assert np.all(pose.translation >= positions.min(0) - 1e-9)
    assert np.all(pose.translation <= positions.max(0) + 1e-9)


def test_save_load_round_trip_answers_the_same(fitted, world, tmp_path):
    fitted.save(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["database.npz", "state.json"]
    m = len(fitted.database)
    assert fitted.storage_bytes() == m * (20 * 60 * 4 + 20 * 4 + 12 * 8)
    loaded = ScanContextLocalizer(ScanContextConfig())
    loaded.load(tmp_path)
    cloud = PointCloud(scan(world, loop_poses(MAP_FRAMES)[33], seed=9))
    np.testing.assert_allclose(loaded.localize(cloud).matrix, fitted.localize(cloud).matrix)
    other = ScanContextLocalizer(ScanContextConfig(num_sectors=30))
    with pytest.raises(LocalizerError, match="num_sectors"):
        other.load(tmp_path)


def test_errors_are_typed(fitted):
    with pytest.raises(LocalizerError, match="not fitted"):
        ScanContextLocalizer(ScanContextConfig()).localize(PointCloud(np.ones((5, 3), np.float32)))
    with pytest.raises(InvalidInputError):
        fitted.localize(PointCloud(np.full((5, 3), np.nan, np.float32)))
    with pytest.raises(LocalizerError, match="points within"):
        fitted.localize(PointCloud(np.full((5, 3), 500.0, np.float32)))


def test_indoor_range_comes_from_the_map(tmp_path):
    rng = np.random.default_rng(0)
    room = np.column_stack([rng.uniform(-2, 2, 4000), rng.uniform(-2.5, 2.5, 4000),
                            rng.uniform(-1, 1.5, 4000)])
    poses = np.tile(np.eye(4), (6, 1, 1))
    poses[:, 0, 3] = np.linspace(-1, 1, 6)
    seq = make_sequence("room", room, poses, environment="indoor")
    loc = ScanContextLocalizer(ScanContextConfig())
    loc.fit([seq], FitContext(work_dir=tmp_path))
    assert 2.0 < loc.max_range_m < 4.5
    assert isinstance(loc.localize(seq[2].cloud), Pose)


def test_shift_distances_match_a_direct_loop():
    rng = np.random.default_rng(4)
    query = rng.random((5, 12)) * (rng.random((1, 12)) > 0.3)  # some empty columns
    candidates = rng.random((3, 5, 12)) * (rng.random((3, 1, 12)) > 0.3)
    got = shift_distances(query, candidates)
    for k in range(3):
        for n in range(12):
            cosines = []
            for j in range(12):
                a, b = query[:, j], candidates[k][:, (j + n) % 12]
                if np.linalg.norm(a) > 0 and np.linalg.norm(b) > 0:
                    cosines.append(a @ b / np.linalg.norm(a) / np.linalg.norm(b))
            expected = 1.0 - np.mean(cosines) if cosines else 1.0
            assert got[k, n] == pytest.approx(expected, abs=1e-5)
