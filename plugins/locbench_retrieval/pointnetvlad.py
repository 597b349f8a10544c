"""PointNetVLAD (Uy & Lee, CVPR 2018) in PyTorch: PointNet -> NetVLAD -> FC -> context gating -> L2.

Tensor contracts (channels last, as nn.Linear wants them):
- input points [B, N, 3] float32, sensor frame scaled by 1 / max_range (unitless, about [-1, 1]);
- per-point features [B, N, F] (F = feature_dim, 1024 in the paper);
- NetVLAD residuals [B, F, K] (K = num_clusters, 64), intra-normalised per cluster, flattened to
  [B, F * K] and L2-normalised; FC to [B, D] (D = output_dim, 256), batch norm, context gating,
  then L2 normalisation: the descriptor lies on the unit sphere, so squared distances are in [0, 4].

The lazy quadruplet loss (paper Eq. 4, squared Euclidean distances, `best positive` = the closest):
  L = max_j [alpha + d(q, p*) - d(q, n_j)]_+  +  max_j [beta + d(q, p*) - d(n*, n_j)]_+
with alpha = 0.5, beta = 0.2, where n* is a negative of q that is also a negative of every n_j.
"""

from __future__ import annotations

import math

import torch
from torch import nn
from torch.nn import functional as F


class SharedMLP(nn.Module):
    """Point-wise Linear + BatchNorm + ReLU layers on [B, N, C_in] -> [B, N, C_out]."""

    def __init__(self, channels: list[int]):
        super().__init__()
        self.linears = nn.ModuleList(nn.Linear(a, b, bias=False) for a, b in zip(channels, channels[1:]))
        self.norms = nn.ModuleList(nn.BatchNorm1d(b) for b in channels[1:])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        b, n, _ = x.shape
        for linear, norm in zip(self.linears, self.norms):
            x = linear(x)
            x = F.relu(norm(x.reshape(b * n, -1)).reshape(b, n, -1))  # norm: Identity once folded
        return x


class TransformNet(nn.Module):
    """PointNet T-Net: [B, N, C] -> a [B, C, C] transform, initialised to the identity."""

    def __init__(self, channels: int):
        super().__init__()
        self.channels = channels
        self.mlp = SharedMLP([channels, 64, 128, 1024])
        self.head = nn.Sequential(nn.Linear(1024, 512, bias=False), nn.BatchNorm1d(512), nn.ReLU(),
                                  nn.Linear(512, 256, bias=False), nn.BatchNorm1d(256), nn.ReLU(),
                                  nn.Linear(256, channels * channels))
        nn.init.zeros_(self.head[-1].weight)
        nn.init.zeros_(self.head[-1].bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        pooled = self.mlp(x).amax(dim=1)  # [B, 1024]
        eye = torch.eye(self.channels, device=x.device, dtype=pooled.dtype)
        return self.head(pooled).reshape(-1, self.channels, self.channels) + eye


class PointNetFeatures(nn.Module):
    """PointNet up to the layer before max pooling: [B, N, 3] -> [B, N, feature_dim]."""

    def __init__(self, feature_dim: int = 1024, input_transform: bool = True,
                 feature_transform: bool = False):
        super().__init__()
        self.input_tnet = TransformNet(3) if input_transform else None
        self.mlp1 = SharedMLP([3, 64, 64])
        self.feature_tnet = TransformNet(64) if feature_transform else None
        self.mlp2 = SharedMLP([64, 64, 128, feature_dim])

    def forward(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """Per-point features [B, N, F] and the feature transform [B, 64, 64] (None without it)."""
        x = points
        if self.input_tnet is not None:
            x = torch.bmm(x, self.input_tnet(x))
        x = self.mlp1(x)
        transform = None
        if self.feature_tnet is not None:
            transform = self.feature_tnet(x)
            x = torch.bmm(x, transform)
        return self.mlp2(x), transform


class NetVLAD(nn.Module):
    """NetVLAD pooling as in PointNetVLAD (`NetVLADLoupe`): [B, N, F] -> [B, D], L2-normalised."""

    def __init__(self, feature_dim: int, num_clusters: int, output_dim: int, context_gating: bool = True):
        super().__init__()
        self.feature_dim, self.num_clusters = feature_dim, num_clusters
        scale = 1.0 / math.sqrt(feature_dim)
        self.cluster_weights = nn.Parameter(torch.randn(feature_dim, num_clusters) * scale)
        self.cluster_centres = nn.Parameter(torch.randn(1, feature_dim, num_clusters) * scale)
        self.assignment_norm = nn.BatchNorm1d(num_clusters)
        self.hidden = nn.Parameter(torch.randn(feature_dim * num_clusters, output_dim) * scale)
        self.hidden_norm = nn.BatchNorm1d(output_dim)
        self.gating = ContextGating(output_dim) if context_gating else None

    def forward(self, features: torch.Tensor) -> torch.Tensor:
        b, n, f = features.shape
        activation = features.reshape(b * n, f) @ self.cluster_weights
        activation = F.softmax(self.assignment_norm(activation), dim=-1).reshape(b, n, self.num_clusters)
        weight_sum = activation.sum(dim=1, keepdim=True)  # [B, 1, K]
        vlad = torch.bmm(features.transpose(1, 2), activation) - weight_sum * self.cluster_centres
        vlad = F.normalize(vlad, dim=1)  # intra-normalisation over F, per cluster
        vlad = F.normalize(vlad.reshape(b, f * self.num_clusters), dim=1)
        out = self.hidden_norm(vlad @ self.hidden)
        if self.gating is not None:
            out = self.gating(out)
        return F.normalize(out, dim=1)


class ContextGating(nn.Module):
    """y = x * sigmoid(BN(x W)) on [B, D]."""

    def __init__(self, dim: int):
        super().__init__()
        self.weights = nn.Parameter(torch.randn(dim, dim) / math.sqrt(dim))
        self.norm = nn.BatchNorm1d(dim)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x * torch.sigmoid(self.norm(x @ self.weights))


class PointNetVLAD(nn.Module):
    """[B, N, 3] scaled points -> [B, output_dim] unit descriptors (and the feature transform)."""

    def __init__(self, feature_dim: int = 1024, num_clusters: int = 64, output_dim: int = 256,
                 input_transform: bool = True, feature_transform: bool = False,
                 context_gating: bool = True):
        super().__init__()
        self.backbone = PointNetFeatures(feature_dim, input_transform, feature_transform)
        self.pool = NetVLAD(feature_dim, num_clusters, output_dim, context_gating)

    def forward(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        if points.ndim != 3 or points.shape[-1] != 3:
            raise ValueError(f"PointNetVLAD expects points [B, N, 3], got {tuple(points.shape)}")
        features, transform = self.backbone(points)
        return self.pool(features.float()), transform


def fold_batchnorm(model: nn.Module) -> nn.Module:
    """An eval-mode copy of `model` with the BatchNorm of every shared MLP and T-Net head folded
    into the Linear before it (W' = s W, b' = beta - s mean, s = gamma / sqrt(var + eps)): the same
    function up to float rounding, without a normalisation pass over every point. Inference only."""
    import copy  # noqa: PLC0415

    from torch.nn.utils.fusion import fuse_linear_bn_eval  # noqa: PLC0415

    folded = copy.deepcopy(model).eval()
    for module in folded.modules():
        if isinstance(module, SharedMLP):
            for i, (linear, norm) in enumerate(zip(module.linears, module.norms)):
                module.linears[i] = fuse_linear_bn_eval(linear, norm)
                module.norms[i] = nn.Identity()
        elif isinstance(module, TransformNet):
            layers = list(module.head)
            for i in range(len(layers) - 1):
                if isinstance(layers[i], nn.Linear) and isinstance(layers[i + 1], nn.BatchNorm1d):
                    layers[i], layers[i + 1] = fuse_linear_bn_eval(layers[i], layers[i + 1]), nn.Identity()
            module.head = nn.Sequential(*layers)
    return folded


def feature_transform_penalty(transform: torch.Tensor | None) -> torch.Tensor:
    """PointNet's orthogonality regulariser ||I - A A^T||_F^2, mean over the batch (0 without A)."""
    if transform is None:
        return torch.zeros(())
    eye = torch.eye(transform.shape[1], device=transform.device)
    return ((eye - transform @ transform.transpose(1, 2)) ** 2).sum(dim=(1, 2)).mean()


def lazy_quadruplet_loss(embeddings: torch.Tensor, positions: torch.Tensor, positive_radius: float,
                         negative_radius: float, margin_negative: float, margin_other: float,
                         generator: torch.Generator | None = None) -> tuple[torch.Tensor, dict]:
    """Lazy quadruplet loss over all anchors of a batch (in-batch tuples).

    embeddings [B, D] (unit vectors), positions [B, 3] (metres, world frame). For each anchor i:
    positives are other batch members within positive_radius, negatives those beyond
    negative_radius; d(.,.) is the squared Euclidean distance of embeddings. p* is i's closest
    positive in embedding space; n* is drawn at random among i's negatives, and the second term
    runs over i's negatives that are also n*'s negatives. Anchors without a positive or a
    negative are skipped. Returns (mean loss, stats)."""
    squared = torch.cdist(embeddings, embeddings).pow(2)
    geometric = torch.cdist(positions, positions)
    b = len(embeddings)
    not_self = ~torch.eye(b, dtype=torch.bool, device=embeddings.device)
    positive = (geometric < positive_radius) & not_self
    negative = geometric > negative_radius
    usable = positive.any(dim=1) & negative.any(dim=1)
    if not bool(usable.any()):
        return embeddings.sum() * 0.0, {"anchors": 0, "active": 0.0}
    inf = torch.tensor(float("inf"), device=embeddings.device)
    best_positive = torch.where(positive, squared, inf).amin(dim=1)  # [B]
    term_negative = torch.where(negative, F.relu(margin_negative + best_positive[:, None] - squared),
                                torch.zeros_like(squared)).amax(dim=1)
    # n*: one random negative per anchor
    random_scores = torch.rand(b, b, generator=generator, device=embeddings.device)
    other = torch.where(negative, random_scores, -inf).argmax(dim=1)  # [B]
    other_mask = negative & negative[other]  # j negative of i and of n*
    term_other = torch.where(other_mask, F.relu(margin_other + best_positive[:, None] - squared[other]),
                             torch.zeros_like(squared)).amax(dim=1)
    loss = (term_negative + term_other)[usable].mean()
    active = float(((term_negative > 0) | (term_other > 0))[usable].float().mean())
    return loss, {"anchors": int(usable.sum()), "active": active}
