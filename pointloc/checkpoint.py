"""Checkpoints: atomic writes (temp file + fsync + rename) and `weights_only=True` loading.

A checkpoint is a dict of tensors and plain Python values only (no pickled objects), with
`format` and `complete` keys; a file without them, or truncated, raises CheckpointError.
"""

from __future__ import annotations

import os
import platform
import tempfile
from pathlib import Path
from typing import Any

import torch

import pointloc
from pointloc.errors import CheckpointError

FORMAT = "pointloc-checkpoint-v1"


def versions() -> dict[str, str]:
    """Software versions recorded in every checkpoint."""
    return {"pointloc": pointloc.__version__, "torch": str(torch.__version__),
            "python": platform.python_version()}


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write payload atomically: a killed process leaves the old file or none, never half a file."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = dict(payload, format=FORMAT, versions=versions(), complete=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as handle:
            torch.save(data, handle)
            handle.flush()
            os.fsync(handle.fileno())
        os.chmod(tmp, 0o644)  # mkstemp makes 0600; a checkpoint is an ordinary file
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | Path, map_location: str | torch.device = "cpu") -> dict[str, Any]:
    """Load with weights_only=True; raises CheckpointError when missing, corrupt or incomplete."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no checkpoint there")
    try:
        data = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # truncated zip, unpickling refused, ...
        raise CheckpointError(f"{path}: not a loadable checkpoint ({type(exc).__name__}: {exc})") from exc
    if not isinstance(data, dict) or data.get("format") != FORMAT or data.get("complete") is not True:
        raise CheckpointError(f"{path}: not a complete {FORMAT} file")
    return data
