"""PointLoc's loss (MapNet/AtLoc form) with learnable balance weights.

    L = ||t - t_hat||_1 e^(-beta) + beta + ||log q - log q_hat||_1 e^(-gamma) + gamma

The L1 norms are summed over the 3 components and averaged over the batch; t is in the
standardised target space. beta and gamma start at beta0 = 0 and gamma0 = -3 (paper).
"""

from __future__ import annotations

import torch
from torch import nn


class PoseLoss(nn.Module):
    """Learnable-weight L1 pose loss. Inputs [B, 3] each; returns a scalar (float32)."""

    def __init__(self, beta0: float = 0.0, gamma0: float = -3.0, learnable: bool = True):
        super().__init__()
        self.beta = nn.Parameter(torch.tensor(float(beta0)), requires_grad=learnable)
        self.gamma = nn.Parameter(torch.tensor(float(gamma0)), requires_grad=learnable)

    def forward(self, t_pred: torch.Tensor, log_q_pred: torch.Tensor, t_true: torch.Tensor,
                log_q_true: torch.Tensor) -> tuple[torch.Tensor, dict[str, float]]:
        t_l1 = (t_pred.float() - t_true).abs().sum(-1).mean()
        q_l1 = (log_q_pred.float() - log_q_true).abs().sum(-1).mean()
        loss = t_l1 * torch.exp(-self.beta) + self.beta + q_l1 * torch.exp(-self.gamma) + self.gamma
        return loss, {"t_l1": float(t_l1.detach()), "q_l1": float(q_l1.detach())}
