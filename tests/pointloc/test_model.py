"""Network structure: parameter count, gradients, attention axis, variants."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from pointloc.config import PointLocConfig, paper_config, tiny_config
from pointloc.losses import PoseLoss
from pointloc.model import PointLocNet, attention_mask, build_model, parameter_count

from ..batchnorm import with_batchnorm_statistics

PAPER_PARAMETERS = 3.3e6


def test_paper_configuration_has_3_3_million_parameters():
    count = parameter_count(build_model(paper_config()))
    assert abs(count - PAPER_PARAMETERS) / PAPER_PARAMETERS < 0.03, count
    # ~13 MB in float32, as the paper says
    assert 12.5e6 < 4 * count < 13.5e6


def test_ablations_change_the_network_as_described():
    full = build_model(paper_config())
    no_attention = build_model(paper_config(attention=False))
    two_fc = build_model(paper_config(regressor="two-fc"))
    assert parameter_count(full) - parameter_count(no_attention) == 256 * 256 + 256
    assert parameter_count(two_fc) < parameter_count(full)
    # The point count does not change the weights (same network, fewer input points).
    assert parameter_count(build_model(paper_config(num_points=4096))) == parameter_count(full)


def _xyz(batch: int, n: int, seed: int = 0) -> torch.Tensor:
    return torch.from_numpy(np.random.default_rng(seed).uniform(-2, 2, (batch, n, 3)).astype(np.float32))


@pytest.mark.parametrize("overrides", [{}, {"regressor": "two-fc"}, {"attention": False},
                                       {"architecture": "dcp-pointnet"},
                                       {"architecture": "dcp-dgcnn"}])
def test_every_parameter_receives_a_gradient(overrides):
    torch.manual_seed(0)
    config = tiny_config(**overrides)
    model = build_model(config)
    loss_fn = PoseLoss(config.beta0, config.gamma0)
    xyz = _xyz(3, config.num_points)
    t, q = model(xyz)
    assert t.shape == (3, 3) and q.shape == (3, 3)
    loss, _ = loss_fn(t, q, torch.randn(3, 3), torch.randn(3, 3) * 0.3)
    loss.backward()
    params = list(model.named_parameters()) + list(loss_fn.named_parameters())
    missing = [name for name, p in params if p.grad is None or not torch.any(p.grad != 0)]
    assert not missing, missing


def test_attention_mask_is_per_channel_and_broadcast_over_points():
    """The mask is [B, 1, C]: one gate per channel, shared by all N points (N != C here)."""
    torch.manual_seed(0)
    batch, points, channels = 2, 7, 5
    linear = torch.nn.Linear(channels, channels)
    features = torch.randn(batch, points, channels)
    mask = attention_mask(features, linear)
    assert mask.shape == (batch, 1, channels)
    assert torch.all((mask > 0) & (mask < 1))
    # Invariant to the order of the points, as a set function must be.
    perm = torch.randperm(points)
    assert torch.allclose(attention_mask(features[:, perm], linear), mask)
    # Masked features: each channel scaled by one factor across all points.
    masked = features * mask
    ratio = masked / features
    assert torch.allclose(ratio, ratio[:, :1].expand_as(ratio), atol=1e-6)
    # ... and the factors differ between channels (a per-point gate would be constant per row).
    assert not torch.allclose(ratio[:, 0, :], ratio[:, 0, :1].expand(-1, channels))


def test_network_applies_the_mask_on_sa4_features_with_n_not_equal_c():
    config = tiny_config()  # SA3: 16 centres x 32 channels
    model = PointLocNet(config).eval()
    captured = {}
    model.attention.register_forward_hook(lambda m, i, o: captured.update(inp=i[0], out=o))
    with torch.no_grad():
        model(_xyz(2, config.num_points))
    assert captured["inp"].shape == (2, 16, 32)
    mask = torch.sigmoid(captured["out"].max(dim=1, keepdim=True).values)
    assert mask.shape == (2, 1, 32)


def test_default_config_is_the_cpu_sized_one_and_valid():
    config = PointLocConfig()
    assert config.architecture == "pointloc" and config.attention
    assert len(config.sa_centres) == 4 and config.sa_centres[0] <= config.num_points
    with pytest.raises(ValueError, match="centres"):
        PointLocConfig(num_points=100)
    with pytest.raises(ValueError):
        PointLocConfig(no_such_key=1)


def _with_batchnorm_statistics(config: PointLocConfig) -> torch.nn.Module:
    """A model whose BatchNorm running statistics and affine terms are not the identity."""
    torch.manual_seed(0)
    return with_batchnorm_statistics(
        build_model(config), lambda: [(_xyz(4, config.num_points, seed) * 3.0,) for seed in range(3)])


@pytest.mark.parametrize("architecture", ["pointloc", "dcp-pointnet", "dcp-dgcnn"])
def test_folded_batchnorm_is_the_same_function(architecture):
    """What inference runs (BatchNorm folded into the Linear layers, pool before the last ReLU)
    equals the trained network in eval mode."""
    from pointloc.model import fold_batchnorm  # noqa: PLC0415

    config = tiny_config(architecture=architecture)
    model = _with_batchnorm_statistics(config)
    folded = fold_batchnorm(model)
    assert not any(isinstance(m, torch.nn.BatchNorm1d) for m in folded.modules())
    assert any(isinstance(m, torch.nn.BatchNorm1d) for m in model.modules())  # a copy
    xyz = _xyz(3, config.num_points, seed=7) * 3.0
    with torch.no_grad():
        for a, b in zip(model(xyz), folded(xyz)):
            torch.testing.assert_close(b, a, atol=1e-5, rtol=1e-4)


def test_pooling_before_the_last_relu_matches_relu_then_max():
    from pointloc.model import SharedMLP  # noqa: PLC0415

    torch.manual_seed(0)
    mlp = SharedMLP(5, [8, 6]).eval()
    x = torch.randn(2, 7, 9, 5, requires_grad=True)
    pooled = mlp(x, pool_dim=2)
    torch.testing.assert_close(pooled, mlp(x).max(dim=2).values)
    pooled.sum().backward()
    grad = x.grad.clone()
    x.grad = None
    mlp(x).max(dim=2).values.sum().backward()
    torch.testing.assert_close(grad, x.grad)


def test_pose_head_runs_in_float32_under_bf16_autocast():
    config = tiny_config()
    model = build_model(config).eval()
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        t, q = model(_xyz(2, config.num_points))
    assert t.dtype == torch.float32 and q.dtype == torch.float32
