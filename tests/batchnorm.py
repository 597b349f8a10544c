"""A test helper: give a torch model BatchNorm statistics that are not the identity."""

from __future__ import annotations

from typing import Callable


def with_batchnorm_statistics(model, forward_batches: Callable[[], list]):
    """Randomise every BatchNorm1d's affine terms, run `forward_batches()` inputs through the model
    in training mode (so the running mean/var move), and return it in eval mode."""
    import torch  # noqa: PLC0415 - only the torch tests import this module

    model.train()
    with torch.no_grad():
        for module in model.modules():
            if isinstance(module, torch.nn.BatchNorm1d):
                module.weight.uniform_(0.5, 1.5)
                module.bias.uniform_(-0.2, 0.2)
        for inputs in forward_batches():
            model(*inputs)
    return model.eval()
