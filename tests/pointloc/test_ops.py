"""FPS and ball query against a brute-force numpy reference, and the fast path against torch."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pointloc.errors import PointLocInputError
from pointloc.ops import (LayerSpec, ball_query, ball_query_torch, compute_geometry,
                          farthest_point_sample, farthest_point_sample_torch, gather_points,
                          open3d_ops)


def fps_numpy(xyz: np.ndarray, count: int) -> np.ndarray:
    """Textbook FPS from point 0: add the point with the largest distance to the chosen set."""
    chosen = [0]
    for _ in range(count - 1):
        d = np.min(((xyz[:, None, :] - xyz[None, chosen, :]) ** 2).sum(-1), axis=1)
        chosen.append(int(np.argmax(d)))
    return np.array(chosen)


def ball_query_numpy(xyz: np.ndarray, centres: np.ndarray, radius: float, k: int) -> np.ndarray:
    out = np.zeros((len(centres), k), dtype=np.int64)
    for j, c in enumerate(centres):
        inside = np.flatnonzero(((xyz - c) ** 2).sum(-1) < radius ** 2)[:k]
        first = inside[0] if len(inside) else 0
        out[j] = np.concatenate([inside, np.full(k - len(inside), first)])
    return out


@pytest.fixture
def clouds() -> torch.Tensor:
    rng = np.random.default_rng(3)
    # Clustered + sparse points, so some balls overflow K and some need padding.
    dense = rng.normal(0.0, 0.3, (2, 300, 3))
    sparse = rng.uniform(-4.0, 4.0, (2, 200, 3))
    return torch.from_numpy(np.concatenate([dense, sparse], axis=1).astype(np.float32))


def test_torch_fps_and_ball_query_match_numpy_brute_force(clouds):
    centre_idx = farthest_point_sample_torch(clouds, 40)
    assert centre_idx.dtype == torch.int64 and centre_idx.shape == (2, 40)
    for b in range(2):
        xyz = clouds[b].double().numpy()
        np.testing.assert_array_equal(centre_idx[b].numpy(), fps_numpy(xyz, 40))
    centres = gather_points(clouds, centre_idx)
    group = ball_query_torch(clouds, centres, 0.5, 16)
    assert group.shape == (2, 40, 16)
    padded = 0
    for b in range(2):
        ref = ball_query_numpy(clouds[b].numpy(), centres[b].numpy(), 0.5, 16)
        np.testing.assert_array_equal(group[b].numpy(), ref)
        padded += int((ref[:, -1] == ref[:, 0]).sum())
    assert 0 < padded < 80  # both cases occurred: full balls and padded balls


def test_ball_query_chunking_does_not_change_the_answer(clouds):
    centres = gather_points(clouds, farthest_point_sample_torch(clouds, 33))
    whole = ball_query_torch(clouds, centres, 0.8, 8)
    chunked = ball_query_torch(clouds, centres, 0.8, 8, chunk_elements=2 * 500 * 5)  # 5 centres/chunk
    assert torch.equal(whole, chunked)


def test_more_samples_than_points_pads_with_the_first_index():
    xyz = torch.tensor([[[0.0, 0, 0], [0.1, 0, 0], [5.0, 0, 0]]])
    idx = ball_query_torch(xyz, xyz[:, :1], 1.0, 6)
    assert idx.tolist() == [[[0, 1, 0, 0, 0, 0]]]


@pytest.mark.skipif(open3d_ops() is None, reason="open3d.ml.torch ops unavailable")
def test_open3d_fast_path_matches_torch_reference(clouds):
    fast = farthest_point_sample(clouds, 40, backend="open3d")
    ref = farthest_point_sample(clouds, 40, backend="torch")
    assert torch.equal(fast, ref)
    centres = gather_points(clouds, ref)
    assert torch.equal(ball_query(clouds, centres, 0.5, 16, backend="open3d"),
                       ball_query(clouds, centres, 0.5, 16, backend="torch"))
    layers = [LayerSpec(64, 0.4, 8), LayerSpec(16, 1.0, 8)]
    for (c1, g1), (c2, g2) in zip(compute_geometry(clouds, layers, "open3d"),
                                  compute_geometry(clouds, layers, "torch")):
        assert torch.equal(c1, c2) and torch.equal(g1, g2)


def test_bad_inputs_raise_typed_errors(clouds):
    with pytest.raises(PointLocInputError, match="cannot sample"):
        farthest_point_sample(clouds, 10_000, backend="torch")
    with pytest.raises(PointLocInputError, match="shape"):
        farthest_point_sample(clouds[0], 4, backend="torch")
