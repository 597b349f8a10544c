"""Bad input and localizer faults inside a real run: each bad scan or bad answer fails its own frame
with a reason that names the file, the frame and what is wrong; the run goes on; failed frames
count against recall. Plus the CLI's messages for bad pose files, names and options, and the
run folder's hygiene on resume."""


import numpy as np
import pytest

from locbench.cli import main
from locbench.config import StrictModel
from locbench.errors import ConfigError, LocalizerError
from locbench.plugins import load_plugins
from locbench.protocols import Localizer
from locbench.results import RunFolder
from locbench.runner import RunConfig, run_benchmark
from locbench.testing import tiny_dataset
from locbench.types import Pose

from tests.datasets.dataset_writers import kitti_lines, pose


class NoConfig(StrictModel):
    pass


def run_folder(tmp_path, root, methods, registry=None, **kw):
    config = RunConfig(dataset=f"folder:{root}", methods=methods, splits={"map": ["map"], "query": ["query"]},
                       cache_dir=str(tmp_path / "cache"), warmup_frames=0, reports=False, **kw)
    return run_benchmark(config, registry=registry or load_plugins(autoload=False).registry,
                         out_dir=tmp_path / "run", progress=False)


# --------------------------------------------------------------------------- bad scans in a run

def test_bad_scans_fail_their_frames_with_file_frame_and_reason(tmp_path, folder_dataset):
    query = folder_dataset / "query"
    good = np.fromfile(query / "000000.bin", dtype="<f4").reshape(-1, 4)
    nan = good.copy()
    nan[3, 1] = np.nan
    nan.tofile(query / "000001.bin")
    absurd = good.copy()
    absurd[0, 0] = 1e12
    absurd.tofile(query / "000002.bin")
    (query / "000003.bin").write_bytes(b"")
    (query / "000004.bin").write_bytes(good.tobytes()[:-6])
    (query / "000005.bin").unlink()
    np.save(query / "000005.npy", good[:, :2])  # wrong shape
    # 5 of 8 frames fail; max_failed_fraction 1.0 keeps the method "ok" to check the frames
    outcome = run_folder(tmp_path, folder_dataset, ["mean-pose"], max_failed_fraction=1.0)
    method = outcome.results["methods"]["mean-pose"]
    assert method["status"] == "ok"
    assert method["summary"]["frames"] == 8 and method["summary"]["failed_frames"] == 5
    records = RunFolder(outcome.run_dir).read_sequence("mean-pose", "query")
    reasons = {r.frame: r.reason for r in records if not r.ok}
    expected = {1: ("000001.bin", "NaN or inf"), 2: ("000002.bin", "absurd coordinate 1e+12 m"),
                3: ("000003.bin", "size 0 bytes"), 4: ("000004.bin", "truncated"),
                5: ("000005.npy", "got shape (512, 2)")}
    assert set(reasons) == set(expected)
    for frame, (name, what) in expected.items():
        reason = reasons[frame]
        assert reason.startswith("bad input: ") and str(query / name) in reason, reason
        assert f"frame {frame}" in reason and what in reason, reason


def test_a_scan_the_reader_chokes_on_fails_one_frame_not_the_method(tmp_path, folder_dataset):
    """A reader bug (here: np.load's EOFError on an empty .npy) must not take the method down."""
    query = folder_dataset / "query"
    (query / "000002.bin").unlink()
    (query / "000002.npy").write_bytes(b"")
    # 5 of 8 frames fail; max_failed_fraction 1.0 keeps the method "ok" to check the frames
    outcome = run_folder(tmp_path, folder_dataset, ["mean-pose"], max_failed_fraction=1.0)
    method = outcome.results["methods"]["mean-pose"]
    assert method["status"] == "ok", method.get("error")
    assert method["summary"]["failed_frames"] == 1
    (record,) = [r for r in RunFolder(outcome.run_dir).read_sequence("mean-pose", "query") if not r.ok]
    assert record.frame == 2 and record.reason.startswith("bad input: ")
    assert str(query / "000002.npy") in record.reason and "frame 2" in record.reason


# ----------------------------------------------------------------------- localizer faults in a run

class Answers(Localizer):
    """Answers the ground truth of the query frame, except on frames that fault in a given way."""

    truth: np.ndarray = np.zeros((0, 4, 4))
    faults: dict[int, str] = {}

    def fit(self, map_sequences, context):
        pass

    def reset(self, sequence):
        self.i = -1

    def localize(self, cloud):
        self.i += 1
        fault = self.faults.get(self.i)
        if fault == "raise":
            raise RuntimeError("index out of range in the matcher")
        if fault == "localizer-error":
            raise LocalizerError("no convergence")
        if fault == "none":
            return None
        if fault == "matrix":
            return np.eye(4)
        if fault == "nan":
            return Pose(np.full((4, 4), np.nan))
        if fault == "skew":
            m = self.truth[self.i].copy()
            m[:3, :3] *= 1.01  # 1 % scale: not orthonormal
            return Pose(m)
        if fault == "reflection":
            m = self.truth[self.i].copy()
            m[:3, 2] *= -1
            return Pose(m)
        if fault == "last-row":
            m = self.truth[self.i].copy()
            m[3, 0] = 0.5
            return Pose(m)
        return Pose(self.truth[self.i])

    def storage_bytes(self):
        return 0

    def save(self, directory):
        pass

    def load(self, directory):
        pass


def test_faulty_answers_fail_their_frames_and_count_against_recall(tmp_path, folder_dataset):
    Answers.truth = tiny_dataset(0).split("query")[0].frame_poses
    Answers.faults = {0: "raise", 1: "none", 2: "matrix", 3: "nan", 4: "skew", 5: "reflection", 6: "last-row"}
    registry = load_plugins(autoload=False).registry
    registry.add_localizer("answers", Answers, NoConfig)
    outcome = run_folder(tmp_path, folder_dataset, ["answers", "mean-pose"], registry, max_failed_fraction=1.0)
    methods = outcome.results["methods"]
    summary = methods["answers"]["summary"]
    assert methods["answers"]["status"] == "ok" and methods["mean-pose"]["status"] == "ok"
    assert summary["frames"] == 8 and summary["failed_frames"] == 7
    for recall in summary["recall"].values():
        assert recall == pytest.approx(1 / 8)  # the one good frame is exact; failures are misses
    reasons = {r.frame: r.reason for r in RunFolder(outcome.run_dir).read_sequence("answers", "query")}
    assert reasons[0] == "crash: RuntimeError: index out of range in the matcher"
    assert reasons[1] == "invalid pose: localize returned NoneType, not Pose"
    assert reasons[2] == "invalid pose: localize returned ndarray, not Pose"
    assert reasons[3] == "invalid pose: pose has non-finite entries"
    assert reasons[4].startswith("invalid pose: rotation is not orthonormal")
    assert reasons[5] == "invalid pose: rotation is a reflection (det R < 0)"
    assert reasons[6].startswith("invalid pose: pose's last row")
    assert reasons[7] == ""
    assert summary["failure_reasons"] == {"crash": 1, "invalid pose": 6}


def test_recall_counts_failed_frames_as_misses(tmp_path, folder_dataset):
    Answers.truth = tiny_dataset(0).split("query")[0].frame_poses
    Answers.faults = {1: "localizer-error", 4: "localizer-error", 6: "raise"}
    registry = load_plugins(autoload=False).registry
    registry.add_localizer("answers", Answers, NoConfig)
    summary = run_folder(tmp_path, folder_dataset, ["answers"], registry).results["methods"]["answers"]["summary"]
    assert summary["failed_frames"] == 3
    assert all(r == pytest.approx(5 / 8) for r in summary["recall"].values())


# -------------------------------------------------------------------------- the CLI on bad input

def test_cli_names_file_and_line_of_a_non_orthonormal_pose(tmp_path, folder_dataset, capsys):
    path = folder_dataset / "query" / "poses.txt"
    lines = path.read_text().splitlines()
    bad = pose(1.0)
    bad[1, 1] = 0.5
    lines[2] = kitti_lines([bad]).strip()
    path.write_text("\n".join(lines) + "\n")
    code = main(["run", "--methods", "mean-pose", "--dataset", f"folder:{folder_dataset}", "--map", "map",
                 "--query", "query", "--out", str(tmp_path / "run")])
    assert code == 2
    assert f"{path}, line 3: rotation is not orthonormal" in capsys.readouterr().err


def test_cli_names_file_and_line_of_a_pose_count_mismatch(tmp_path, folder_dataset, capsys):
    path = folder_dataset / "query" / "poses.txt"
    path.write_text("\n".join(path.read_text().splitlines()[:5]) + "\n")
    code = main(["run", "--methods", "mean-pose", "--dataset", f"folder:{folder_dataset}", "--out",
                 str(tmp_path / "run")])
    assert code == 2
    assert f"{path}, line 6: 5 poses for 8 scans" in capsys.readouterr().err


def test_cli_unknown_dataset_kind_lists_the_valid_ones(tmp_path, folder_dataset, capsys):
    code = main(["run", "--methods", "mean-pose", "--dataset", f"kity:{folder_dataset}", "--out",
                 str(tmp_path / "run")])
    assert code == 2
    err = capsys.readouterr().err
    assert "unknown dataset 'kity'; valid datasets: " in err and "folder" in err and "kitti" in err


def test_unknown_dataset_options_are_rejected_with_the_accepted_ones(tmp_path, folder_dataset):
    with pytest.raises(ConfigError, match=r"unknown keys \['nmae'\]; accepted: metadata, name"):
        run_folder(tmp_path, folder_dataset, ["mean-pose"], dataset_options={"nmae": "x"})


def test_unknown_keys_in_a_method_config_file(tmp_path, folder_dataset):
    path = tmp_path / "mean.yaml"
    path.write_text("colour: blue\n")
    with pytest.raises(ConfigError, match=r"config of method 'mean-pose': unknown key 'colour'"):
        run_folder(tmp_path, folder_dataset, [{"name": "mean-pose", "config_file": str(path)}])


# ----------------------------------------------------------------------------- run folder hygiene

def test_resume_removes_temporaries_a_kill_left_behind(tmp_path, folder_dataset):
    """A kill between mkstemp and rename leaves `.NAME.XXXX.tmp`; resume must not keep them."""
    run_folder(tmp_path, folder_dataset, ["mean-pose"])
    run = tmp_path / "run"
    stale = [run / ".results.json.k2j4.tmp", run / "frames" / "mean-pose" / ".query.csv.x81a.tmp",
             run / "methods" / ".mean-pose.json.q0.tmp"]
    for p in stale:
        p.write_text("half")
    (run / "frames" / "mean-pose" / "query.csv").unlink()  # so resume has work to do
    config = RunConfig(dataset=f"folder:{folder_dataset}", methods=["mean-pose"], cache_dir=str(tmp_path / "cache"),
                       splits={"map": ["map"], "query": ["query"]}, warmup_frames=0, reports=False)
    run_benchmark(config, registry=load_plugins(autoload=False).registry, out_dir=run, resume=True, progress=False)
    assert [p for p in run.rglob("*") if p.name.endswith(".tmp")] == []


@pytest.mark.parametrize("name", ["a/../../../../escape", "../../escape", "..", ".hidden/../../x", "x/y", "x" * 300,
                                  "with space", ""])
def test_method_names_that_cannot_name_files_are_refused_before_running(tmp_path, folder_dataset, name):
    from locbench.config import build_config

    with pytest.raises(ConfigError, match="method name|1-80 characters"):
        config = build_config(RunConfig, {"dataset": f"folder:{folder_dataset}", "methods": [
            {"name": name, "localizer": "mean-pose"}]}, where="run config")
        run_benchmark(config, registry=load_plugins(autoload=False).registry, out_dir=tmp_path / "run",
                      progress=False)
    assert not (tmp_path / "run").exists()
    # The run folder's own guard stays: even a name that got past validation stays inside.
    run = (tmp_path / "run").resolve()
    folder = RunFolder(run)
    for path in (folder.frames_path(name, "q"), folder.method_path(name), folder.poses_path(name, "q", "tum"),
                 folder.heartbeat_path(name)):
        assert path.resolve().is_relative_to(run), path


def test_names_that_differ_only_by_case_or_slash_do_not_share_files(tmp_path, folder_dataset):
    with pytest.raises(ConfigError, match="unique"):
        RunConfig(methods=[{"name": "icp", "localizer": "mean-pose"}, {"name": "ICP", "localizer": "mean-pose"}]
                  ).method_entries()
