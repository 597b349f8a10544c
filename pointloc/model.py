"""The PointLoc network and the DCP-style baselines, channels-last (`[B, N, C]`) throughout.

PointLoc (paper, Table I-IV):
    xyz [B, N, 3]
    -> SA1..SA4 (FPS centres, ball query, shared MLP on [offset (+ features)], max over the ball)
    -> self-attention mask M [B, 1, C4] = sigmoid(max_n(Linear(F)))  (see `attention_mask`)
    -> group-all: shared MLP on [xyz, F * M] (C4 + 3 -> 256 -> 512 -> 1024), max over points,
       FC 1024 + LeakyReLU
    -> two branches FC 1024-512-128-64-3 (LeakyReLU 0.2 after all but the last): t and log q.

Outputs are in the training target space: standardised translation and log-quaternion
(`pointloc.data.PoseNormalizer` maps them back to metres and a unit quaternion).

DCP baselines: DCP's PointNet (shared MLP 3-64-64-64-128-E) or DGCNN (4 EdgeConv layers with a
dynamic kNN graph, concat, 1x1 to E) per-point embeddings, max-pooled, then the same FC 1024 and
regressor as PointLoc.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from pointloc.config import PointLocConfig
from pointloc.ops import compute_geometry, gather_points

Geometry = list[tuple[torch.Tensor, torch.Tensor]]


class SharedMLP(nn.Module):
    """Per-point MLP on the last axis: [..., C_in] -> [..., C_out]; Linear + BatchNorm + ReLU
    per layer (nn.Linear on channels-last tensors beats 1x1 Conv2d on CPU)."""

    def __init__(self, in_channels: int, widths: list[int]):
        super().__init__()
        layers: list[nn.Module] = []
        for width in widths:
            layers += [nn.Linear(in_channels, width, bias=False), nn.BatchNorm1d(width),
                       nn.ReLU(inplace=True)]
            in_channels = width
        self.layers = nn.ModuleList(layers)
        self.out_channels = in_channels

    def forward(self, x: torch.Tensor, pool_dim: int | None = None) -> torch.Tensor:
        """x [..., C_in] -> [..., C_out]; with `pool_dim`, the max over that axis of the output.

        When pooling, the final ReLU runs after the max (ReLU is monotonic, so relu(max(h)) =
        max(relu(h)), gradients included): it then touches 1/K of the values.
        """
        shape = x.shape[:-1]
        h = x.reshape(-1, x.shape[-1])
        layers = self.layers if pool_dim is None else self.layers[:-1]
        for layer in layers:
            h = layer(h)
        h = h.reshape(*shape, h.shape[-1])
        if pool_dim is None:
            return h
        return torch.relu(h.max(dim=pool_dim).values)


def set_abstraction(xyz: torch.Tensor, features: torch.Tensor | None, centre_index: torch.Tensor,
                    group_index: torch.Tensor, radius: float, mlp: nn.Module,
                    normalize_offsets: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
    """One PointNet++ SA layer with precomputed geometry.

    xyz [B, N, 3] (m), features [B, N, C] or None, centre_index [B, S], group_index [B, S, K]
    -> (centres [B, S, 3], new_features [B, S, C']) with
    new_features_j = max_{i in ball(j)} mlp([(x_i - x_j) / radius, F_i]).
    """
    centres = gather_points(xyz, centre_index)
    offsets = gather_points(xyz, group_index) - centres.unsqueeze(2)  # [B, S, K, 3]
    if normalize_offsets:
        offsets = offsets / radius
    grouped = offsets
    if features is not None:
        # In the features' dtype (bf16 under autocast): a float32 cat would be cast back anyway.
        grouped = torch.cat([offsets.to(features.dtype), gather_points(features, group_index)], dim=-1)
    return centres, mlp(grouped, pool_dim=2)


def attention_mask(features: torch.Tensor, linear: nn.Linear) -> torch.Tensor:
    """PointLoc's self-attention mask: features [B, N, C] -> mask [B, 1, C] in (0, 1).

    The paper's mask is 1 x C, broadcast over the N points: a per-*channel* gate. A shared MLP
    (one Linear C -> C, applied to each point) scores every channel at every point; a max over the
    point axis (dim 1, the PointNet symmetric function) turns N x C into 1 x C; a sigmoid makes it
    a mask. Applying it as `features * mask` scales channel c of all points alike and is invariant
    to the order of the points. (Pooling over dim 2 instead would give an N x 1 per-point gate;
    that only type-checks by accident when N == C, as with the paper's 256 x 256.)
    """
    return torch.sigmoid(linear(features).max(dim=1, keepdim=True).values)


def _mlp_head(in_features: int, widths: list[int], out_features: int, slope: float) -> nn.Sequential:
    layers: list[nn.Module] = []
    for width in widths:
        layers += [nn.Linear(in_features, width), nn.LeakyReLU(slope)]
        in_features = width
    layers.append(nn.Linear(in_features, out_features))
    return nn.Sequential(*layers)


class PoseRegressor(nn.Module):
    """feature [B, F] -> (t [B, 3], log q [B, 3]).

    "four-fc": two branches FC F-512-128-64-3 with LeakyReLU after all but the last (paper).
    "two-fc": the paper's ablation, two FC layers F-512-6 predicting the 6-DoF pose jointly.
    """

    def __init__(self, config: PointLocConfig, in_features: int):
        super().__init__()
        self.kind = config.regressor
        slope = config.leaky_relu_slope
        if self.kind == "four-fc":
            self.translation = _mlp_head(in_features, config.regressor_hidden, 3, slope)
            self.rotation = _mlp_head(in_features, config.regressor_hidden, 3, slope)
        else:
            self.joint = _mlp_head(in_features, config.regressor_hidden[:1], 6, slope)

    def forward(self, feature: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        # float32 whatever the autocast: bf16's 8-bit mantissa would round t by ~0.4 % of its
        # value (decimetres on a street), and these layers cost nothing next to the encoder.
        with torch.autocast(feature.device.type, enabled=False):
            return self._regress(feature.float())

    def _regress(self, feature: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        if self.kind == "four-fc":
            return self.translation(feature), self.rotation(feature)
        out = self.joint(feature)
        return out[:, :3], out[:, 3:]


class PointLocNet(nn.Module):
    """PointLoc: xyz [B, N, 3] (sensor frame, m) -> (t [B, 3], log q [B, 3]) in target space."""

    def __init__(self, config: PointLocConfig):
        super().__init__()
        self.config = config
        self.layer_specs = config.layer_specs()
        self.sa_mlps = nn.ModuleList()
        channels = 0
        for widths in config.sa_mlps:
            mlp = SharedMLP(channels + 3, widths)
            self.sa_mlps.append(mlp)
            channels = mlp.out_channels
        self.attention = nn.Linear(channels, channels) if config.attention else None
        self.group_all = SharedMLP(channels + 3, config.ga_mlp)
        self.fc = nn.Sequential(nn.Linear(self.group_all.out_channels, config.feature_dim),
                                nn.LeakyReLU(config.leaky_relu_slope))
        self.regressor = PoseRegressor(config, config.feature_dim)

    def geometry(self, xyz: torch.Tensor) -> Geometry:
        """FPS and ball-query indices for xyz [B, N, 3] (no gradient; depends on xyz only)."""
        with torch.no_grad():
            return compute_geometry(xyz, self.layer_specs, self.config.geometry_backend)

    def encode(self, xyz: torch.Tensor, geometry: Geometry | None = None) -> torch.Tensor:
        """xyz [B, N, 3] -> global feature [B, feature_dim]."""
        if geometry is None:
            geometry = self.geometry(xyz)
        features = None
        points = xyz
        for spec, mlp, (centre_index, group_index) in zip(self.layer_specs, self.sa_mlps, geometry):
            points, features = set_abstraction(points, features, centre_index, group_index,
                                               spec.radius, mlp, self.config.normalize_group_xyz)
        if self.attention is not None:
            features = features * attention_mask(features, self.attention)
        pooled = self.group_all(torch.cat([points.to(features.dtype), features], dim=-1), pool_dim=1)
        return self.fc(pooled)

    def forward(self, xyz: torch.Tensor, geometry: Geometry | None = None):
        return self.regressor(self.encode(xyz, geometry))


def knn_indices(features: torch.Tensor, k: int) -> torch.Tensor:
    """k nearest neighbours (self included) in feature space: [B, N, C] -> [B, N, k] (int64)."""
    sq = (features * features).sum(-1)
    dist = sq.unsqueeze(2) - 2 * features @ features.transpose(1, 2) + sq.unsqueeze(1)
    return torch.topk(dist, min(k, features.shape[1]), dim=-1, largest=False).indices


def edge_features(features: torch.Tensor, k: int) -> torch.Tensor:
    """DGCNN edge features: [B, N, C] -> [B, N, k, 2C] = [x_j - x_i, x_i] over the kNN graph."""
    neighbours = gather_points(features, knn_indices(features.detach().float(), k))
    centre = features.unsqueeze(2).expand_as(neighbours)
    return torch.cat([neighbours - centre, centre], dim=-1)


class DcpNet(nn.Module):
    """DCP feature extractor (PointNet or DGCNN) + max pool + PointLoc's FC and regressor."""

    def __init__(self, config: PointLocConfig):
        super().__init__()
        self.config = config
        emb = config.dcp_embedding_dim
        if config.architecture == "dcp-pointnet":
            self.pointnet = SharedMLP(3, [64, 64, 64, 128, emb])
        else:
            self.edge_convs = nn.ModuleList([SharedMLP(2 * c_in, [c_out]) for c_in, c_out in
                                             [(3, 64), (64, 64), (64, 128), (128, 256)]])
            self.fuse = SharedMLP(64 + 64 + 128 + 256, [emb])
        self.fc = nn.Sequential(nn.Linear(emb, config.feature_dim),
                                nn.LeakyReLU(config.leaky_relu_slope))
        self.regressor = PoseRegressor(config, config.feature_dim)

    def geometry(self, xyz: torch.Tensor) -> None:
        return None

    def encode(self, xyz: torch.Tensor, geometry: None = None) -> torch.Tensor:
        if self.config.architecture == "dcp-pointnet":
            return self.fc(self.pointnet(xyz, pool_dim=1))
        h, outputs = xyz, []
        for conv in self.edge_convs:
            h = conv(edge_features(h, self.config.dgcnn_k), pool_dim=2)
            outputs.append(h)
        return self.fc(self.fuse(torch.cat(outputs, dim=-1), pool_dim=1))

    def forward(self, xyz: torch.Tensor, geometry: None = None):
        return self.regressor(self.encode(xyz))


def build_model(config: PointLocConfig) -> nn.Module:
    """The network the config names (`architecture`)."""
    return PointLocNet(config) if config.architecture == "pointloc" else DcpNet(config)


def fold_batchnorm(model: nn.Module) -> nn.Module:
    """An eval-mode copy of `model` with each Linear + BatchNorm1d pair of its shared MLPs folded
    into one Linear (W' = s W, b' = beta - s mean, s = gamma / sqrt(var + eps)).

    The same function as model.eval() up to float rounding, without the BatchNorm pass over every
    grouped point; for inference only (folded weights cannot train BatchNorm).
    """
    from torch.nn.utils.fusion import fuse_linear_bn_eval  # noqa: PLC0415

    folded = copy.deepcopy(model).eval()
    for module in folded.modules():
        if not isinstance(module, SharedMLP):
            continue
        layers: list[nn.Module] = []
        for layer in module.layers:
            if isinstance(layer, nn.BatchNorm1d) and layers and isinstance(layers[-1], nn.Linear):
                layers[-1] = fuse_linear_bn_eval(layers[-1], layer)
            else:
                layers.append(layer)
        module.layers = nn.ModuleList(layers)
    return folded


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
