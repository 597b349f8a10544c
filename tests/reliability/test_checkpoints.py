"""A checkpoint is untrusted input: a pickle that would run code on load is refused (weights_only),
with a clear error, and the code never runs."""

import pytest

pytestmark = pytest.mark.filterwarnings("ignore:Detected pickle protocol")
torch = pytest.importorskip("torch")

from pointloc.checkpoint import load_checkpoint, save_checkpoint
from pointloc.errors import CheckpointError


class Evil:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))  # creating the file proves the payload ran


def test_a_checkpoint_with_a_code_payload_is_refused_and_never_runs(tmp_path):
    marker = tmp_path / "pwned"
    path = tmp_path / "model.pt"
    torch.save({"format": "pointloc-checkpoint-v1", "complete": True, "state": Evil(marker)}, path)
    assert not marker.exists()
    with pytest.raises(CheckpointError, match=r"model\.pt: not a loadable checkpoint \(UnpicklingError"):
        load_checkpoint(path)
    assert not marker.exists()


@pytest.mark.parametrize("damage", ["truncate", "garbage", "empty"])
def test_a_damaged_checkpoint_is_a_checkpoint_error(tmp_path, damage):
    path = save_checkpoint(tmp_path / "model.pt", {"weights": torch.zeros(100)})
    assert load_checkpoint(path)["complete"] is True
    data = path.read_bytes()
    path.write_bytes({"truncate": data[: len(data) // 2], "garbage": b"\x80\x04junk" * 20, "empty": b""}[damage])
    with pytest.raises(CheckpointError, match=r"model\.pt"):
        load_checkpoint(path)



def _vlad_state_with_payload(tmp_path):
    import json

    from locbench_retrieval.vlad import STATE_VERSION

    from locbench.plugins import load_plugins

    registry = load_plugins(autoload=False).registry
    localizer = registry.create("vlad")
    state = tmp_path / "state"
    state.mkdir()
    (state / "state.json").write_text(json.dumps({"version": STATE_VERSION, "max_range_m": 50.0, "seed": 0,
                                                  "config": localizer.config.model_dump()}))
    marker = tmp_path / "pwned"
    torch.save({"weight": Evil(marker)}, state / "weights.pt")
    return localizer, state, marker


def test_vlad_weights_with_a_code_payload_never_run_and_give_a_localizer_error(tmp_path):
    """A fitted-state folder from the cache or a colleague: weights.pt must not run code."""
    from locbench.errors import LocalizerError

    localizer, state, marker = _vlad_state_with_payload(tmp_path)
    with pytest.raises(LocalizerError, match=r"weights\.pt"):
        localizer.load(state)
    assert not marker.exists()
