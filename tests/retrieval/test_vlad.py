import logging

import numpy as np
import pytest

torch = pytest.importorskip("torch")
torch.set_num_threads(1)  # 2 cores shared by several processes: 2 threads ran 20x slower

from locbench.errors import LocalizerError  # noqa: E402
from locbench.protocols import FitContext  # noqa: E402
from locbench.types import PointCloud  # noqa: E402
from locbench_retrieval.common import required_candidate_count  # noqa: E402
from locbench_retrieval.config import VladConfig  # noqa: E402
from locbench_retrieval.pointnetvlad import PointNetVLAD, fold_batchnorm, lazy_quadruplet_loss  # noqa: E402

from ..batchnorm import with_batchnorm_statistics  # noqa: E402
from locbench_retrieval.vlad import VladLocalizer, sample_points  # noqa: E402

from .world import loop_poses, make_sequence, make_world, scan  # noqa: E402

TINY = dict(num_points=256, train_points=128, feature_dim=32, num_clusters=8, output_dim=16,
            places_per_batch=4, views_per_place=2, max_steps=6, embed_batch_size=8, seed=3)


def test_descriptor_is_unit_norm_and_point_order_invariant():
    torch.manual_seed(0)
    model = PointNetVLAD(feature_dim=32, num_clusters=8, output_dim=16).eval()
    points = torch.rand(3, 200, 3)
    with torch.no_grad():
        descriptor, _ = model(points)
        shuffled, _ = model(points[:, torch.randperm(200)])
    assert descriptor.shape == (3, 16)
    torch.testing.assert_close(descriptor.norm(dim=1), torch.ones(3))
    torch.testing.assert_close(descriptor, shuffled, atol=1e-5, rtol=1e-5)
    with pytest.raises(ValueError, match=r"\[B, N, 3\]"):
        model(torch.rand(2, 3, 200))


def test_lazy_quadruplet_loss_values():
    # three places 100 m apart, two scans each; unit embeddings
    positions = torch.tensor([[0.0, 0, 0], [1, 0, 0], [100, 0, 0], [101, 0, 0], [200, 0, 0], [201, 0, 0]])
    good = torch.eye(3).repeat_interleave(2, 0)
    loss, stats = lazy_quadruplet_loss(good, positions, 10, 25, 0.5, 0.2)
    assert loss.item() == pytest.approx(0.0) and stats["anchors"] == 6  # d_pos 0, every d_neg 2
    collapsed = torch.tensor([[1.0, 0, 0]]).repeat(6, 1)
    loss, _ = lazy_quadruplet_loss(collapsed, positions, 10, 25, 0.5, 0.2)
    assert loss.item() == pytest.approx(0.5 + 0.2)  # every distance 0: both margins violated
    # two places only: n*'s negatives and the anchor's negatives never overlap, second term is 0
    loss, _ = lazy_quadruplet_loss(collapsed[:4], positions[:4], 10, 25, 0.5, 0.2)
    assert loss.item() == pytest.approx(0.5)
    lonely = torch.tensor([[0.0, 0, 0], [50, 0, 0]])
    loss, stats = lazy_quadruplet_loss(torch.eye(2), lonely, 10, 25, 0.5, 0.2)
    assert stats["anchors"] == 0 and loss.item() == 0.0


def test_training_steps_lower_the_loss_on_a_fixed_batch():
    torch.manual_seed(0)
    world = make_world(seed=0)
    rng = np.random.default_rng(0)
    places = loop_poses(6)  # 63 m apart
    clouds = [sample_points(scan(world, loop_poses(6, lateral_m=lateral)[i], seed=2 * i + k), 128, 70.0, rng)
              for i in range(6) for k, lateral in enumerate((0.0, 1.5))]
    points = torch.from_numpy(np.stack(clouds))
    positions = torch.from_numpy(np.repeat(places[:, :3, 3], 2, axis=0)).float()
    model = PointNetVLAD(feature_dim=32, num_clusters=8, output_dim=16, input_transform=False)
    generator = torch.Generator().manual_seed(0)
    optimizer = torch.optim.Adam(model.parameters(), lr=3e-3)
    losses = []
    for _ in range(12):
        embeddings, _ = model(points)
        loss, _ = lazy_quadruplet_loss(embeddings, positions, 10, 25, 0.5, 0.2, generator)
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[0] > 0.3  # the untrained descriptors violate the margins
    assert np.mean(losses[-4:]) < 0.25 * losses[0]


def test_sample_points_crops_scales_and_pads():
    rng = np.random.default_rng(0)
    points = np.array([[1.0, 0, 0], [0, 2, 0], [90, 0, 0]], np.float32)
    sample = sample_points(points, 10, 80.0, rng)
    assert sample.shape == (10, 3) and sample.dtype == np.float32
    assert np.all(np.linalg.norm(sample, axis=1) <= 2.0 / 80 + 1e-7)
    with pytest.raises(LocalizerError, match="no point within"):
        sample_points(points[2:], 10, 80.0, rng)


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    world = make_world(seed=0)
    map_sequences = [make_sequence("map-a", world, loop_poses(40), seed=1),
                     make_sequence("map-b", world, loop_poses(40, lateral_m=1.0, phase=0.02), seed=2)]
    validation = [make_sequence("val", world, loop_poses(10, phase=0.05), seed=4)]
    loc = VladLocalizer(VladConfig(**TINY))
    loc.fit(map_sequences, FitContext(work_dir=tmp_path_factory.mktemp("fit"), validation=validation,
                                      logger=logging.getLogger("test")))
    return loc, world


def test_fit_builds_database_and_training_summary(fitted):
    loc, _ = fitted
    assert len(loc.database) == 80 and loc.database.dim == 16
    np.testing.assert_allclose(np.linalg.norm(loc.database.descriptors, axis=1), 1.0, atol=1e-5)
    assert loc.training_summary["steps"] == 6
    assert loc.training_summary["validation"]["frames"] == 10


def test_localize_is_repeatable_and_returns_recall_candidates(fitted):
    loc, world = fitted
    cloud = PointCloud(scan(world, loop_poses(40)[7], seed=11))
    first = loc.localize(cloud)
    candidates = loc.last_candidates()
    assert len(candidates) == required_candidate_count(80) == 25
    assert [c.score for c in candidates] == sorted(c.score for c in candidates)
    np.testing.assert_allclose(first.matrix, loc.database.poses[candidates[0].map_index])
    loc.localize(PointCloud(scan(world, loop_poses(40)[20], seed=12)))
    np.testing.assert_array_equal(loc.localize(cloud).matrix, first.matrix)  # order does not matter
    assert set(loc.frame_diagnostics()) >= {"descriptor_ms", "search_ms"}


def test_vlad_retrieves_the_right_place_far_above_a_random_answer(fitted):
    """What vlad is for: query scans from a new drive (0.5 m aside, 4 deg further along, yaw
    jitter, fresh noise) find a map frame within 25 m far more often than a random map frame does."""
    from locbench.metrics import place_recognition_recall

    loc, world = fitted
    queries = loop_poses(30, lateral_m=0.5, phase=0.07, yaw_noise_deg=5, seed=9)
    candidates = []
    for i, pose in enumerate(queries):
        loc.localize(PointCloud(scan(world, pose, seed=500 + i)))
        candidates.append(np.array([loc.database.poses[c.map_index][:3, 3] for c in loc.last_candidates()]))
    map_positions = loc.database.poses[:, :3, 3]
    recall = place_recognition_recall(candidates, queries[:, :3, 3], map_positions, radius_m=25.0, ns=(1,))
    # a random answer is right as often as map frames lie within 25 m of the query: about 13 %
    random_answer = np.mean(np.linalg.norm(map_positions[None] - queries[:, None, :3, 3], axis=2) <= 25.0)
    assert random_answer < 0.15
    assert recall["queries"] == 30 and recall["recall@1"] >= max(0.5, 3 * random_answer)  # 0.67 measured


def test_save_load_round_trip_and_exact_storage(fitted, tmp_path):
    loc, world = fitted
    loc.save(tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["database.npz", "state.json", "weights.pt"]
    weights = sum(t.numel() * t.element_size() for t in loc.model.state_dict().values())
    assert loc.weight_bytes() == weights
    assert loc.checkpoint_bytes() == (tmp_path / "weights.pt").stat().st_size > weights
    assert loc.storage_bytes() == 80 * (16 * 4 + 96) + loc.checkpoint_bytes()
    loaded = VladLocalizer(VladConfig(**TINY))
    loaded.load(tmp_path)
    cloud = PointCloud(scan(world, loop_poses(40)[3], seed=13))
    np.testing.assert_allclose(loaded.localize(cloud).matrix, loc.localize(cloud).matrix)
    d_loaded = [c.score for c in loaded.last_candidates()]
    loc.localize(cloud)
    np.testing.assert_allclose(d_loaded, [c.score for c in loc.last_candidates()], atol=1e-5)
    with pytest.raises(LocalizerError, match="num_clusters"):
        VladLocalizer(VladConfig(**{**TINY, "num_clusters": 4})).load(tmp_path)


def test_not_fitted_and_cuda_errors_are_typed():
    with pytest.raises(LocalizerError, match="not fitted"):
        VladLocalizer(VladConfig(**TINY)).localize(PointCloud(np.ones((10, 3), np.float32)))
    if not torch.cuda.is_available():
        with pytest.raises(LocalizerError, match="CUDA"):
            VladLocalizer(VladConfig(**{**TINY, "device": "cuda"}))._build_model()


def test_radii_and_range_follow_the_dataset():
    from types import SimpleNamespace

    from locbench_retrieval.common import dataset_radii

    outdoor = SimpleNamespace(metadata={})
    assert dataset_radii(outdoor, "outdoor") == (10.0, 25.0, 25.0)
    indoor = SimpleNamespace(metadata={"recall_radius_m": 0.5})
    assert dataset_radii(indoor, "indoor") == pytest.approx((0.2, 0.5, 0.5))
    given = SimpleNamespace(metadata={"positive_radius_m": 3.0, "negative_radius_m": 7.0})
    assert dataset_radii(given, "outdoor") == (3.0, 7.0, 25.0)
    with pytest.raises(LocalizerError, match="unknown device"):
        from locbench_retrieval.vlad import resolve_device
        resolve_device("tpu")


def test_feature_transform_path_and_its_penalty():
    from locbench_retrieval.pointnetvlad import feature_transform_penalty

    torch.manual_seed(0)
    model = PointNetVLAD(feature_dim=32, num_clusters=4, output_dim=8, feature_transform=True)
    descriptor, transform = model(torch.rand(2, 64, 3))
    assert descriptor.shape == (2, 8) and transform.shape == (2, 64, 64)
    # the T-Net starts at the identity, so the orthogonality penalty starts at 0
    assert feature_transform_penalty(transform).item() == pytest.approx(0.0, abs=1e-6)
    assert feature_transform_penalty(2 * torch.eye(64)[None]).item() == pytest.approx(64 * 9.0)


class _Payload:
    """Pickles to a call of print: weights_only=True must refuse it."""

    def __reduce__(self):
        return (print, ("this must never run",))


def test_corrupt_or_malicious_weights_raise_localizer_error(fitted, tmp_path, capsys):
    loc, _ = fitted
    loc.save(tmp_path)
    torch.save({"weight": _Payload()}, tmp_path / "weights.pt")
    with pytest.raises(LocalizerError, match=r"weights\.pt"):
        VladLocalizer(VladConfig(**TINY)).load(tmp_path)
    assert "must never run" not in capsys.readouterr().out
    (tmp_path / "weights.pt").write_bytes(b"PK\x03\x04 truncated")
    with pytest.raises(LocalizerError, match=r"weights\.pt"):
        VladLocalizer(VladConfig(**TINY)).load(tmp_path)


def test_folded_batchnorm_network_is_the_same_function():
    """What embed() runs (BatchNorm folded into the Linear layers) equals the eval network."""
    torch.manual_seed(0)
    model = with_batchnorm_statistics(PointNetVLAD(32, 4, 16, input_transform=True, feature_transform=True),
                                      lambda: [(torch.randn(4, 64, 3),) for _ in range(3)])
    folded = fold_batchnorm(model)
    points = torch.randn(2, 64, 3)
    with torch.no_grad():
        torch.testing.assert_close(folded(points)[0], model(points)[0], atol=1e-5, rtol=1e-4)
    assert sum(isinstance(m, torch.nn.BatchNorm1d) for m in folded.modules()) < sum(
        isinstance(m, torch.nn.BatchNorm1d) for m in model.modules())
