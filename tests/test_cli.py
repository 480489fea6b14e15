import json

import numpy as np
import pytest

from myodex.cli import main


def _run(capsys, *argv):
    code = main(list(argv))
    out = capsys.readouterr()
    return code, out.out, out.err


def test_tasks_json(capsys):
    code, out, _ = _run(capsys, "tasks", "--set", "paper57", "--json")
    rows = json.loads(out)
    assert code == 0 and len(rows) == 57
    assert {"name", "object", "horizon", "duration"} <= set(rows[0])
    assert rows[0]["name"] == "stamp-stamp1" and rows[0]["horizon"] == 99


def test_unknown_task_exit_code_2_with_suggestions(capsys):
    code, _, err = _run(capsys, "tasks", "--set", "stamp-stamp")
    assert code == 2 and "stamp-stamp1" in err
    code, _, err = _run(capsys, "play", "mouse-lfit", "--kinematic")
    assert code == 2 and "mouse-lift" in err


def test_play_kinematic_json_is_perfect(capsys):
    code, out, _ = _run(capsys, "play", "stamp-stamp1", "--kinematic", "--json")
    metrics = json.loads(out)
    assert code == 0
    assert metrics["success"] == 1.0 and metrics["solved"] is True
    assert metrics["object_error"] < 1e-9 and metrics["orientation_error"] < 1e-6


def test_play_writes_watchable_video(capsys, tmp_path):
    imageio = pytest.importorskip("imageio.v2")
    path = tmp_path / "lift.mp4"
    code, out, _ = _run(capsys, "play", "cylindersmall-lift", "--kinematic", "--video", str(path), "--json")
    assert code == 0 and json.loads(out)["video"] == str(path)
    frames = [frame for frame in imageio.get_reader(str(path), format="ffmpeg")]  # len() is inf
    assert len(frames) == 42 and frames[0].shape == (360, 480, 3)
    assert frames[0].std() > 10  # a rendered scene, not a blank image
    # the video shows the episode: the object is lifted under the hand, so the last frame differs from
    # the first in part of the picture (beyond compression noise), not everywhere
    moved = (np.abs(frames[-1].astype(int) - frames[0].astype(int)).max(axis=-1) > 40).mean()
    assert 0.003 < moved < 0.5, moved


def test_bench_env_json(capsys, monkeypatch):
    """The ceiling replays exactly the env's physics (same states, same controls, same count), and the
    reported rates match the steps and the physics time counted here, independently of the benchmark."""
    import time

    from myodex.env.backend import RolloutBackend

    calls: dict[int, list] = {}  # backend instance -> (state before, ctrl, substeps, seconds) per step
    original = RolloutBackend.step

    def spy(self, ctrl, substeps, env_ids=None):
        before, start = self.state.copy(), time.perf_counter()
        failed = original(self, ctrl, substeps, env_ids)
        calls.setdefault(id(self), []).append((before, np.array(ctrl, copy=True), substeps, time.perf_counter() - start))
        return failed

    monkeypatch.setattr(RolloutBackend, "step", spy)
    code, out, _ = _run(capsys, "bench", "env", "--tasks", "mouse-lift", "--num-envs", "4", "--seconds", "1", "--json",
                        "--env", "num_threads=1")
    result = json.loads(out)
    assert code == 0
    assert result["tasks"] == ["mouse-lift"] and result["num_envs"] == 4 and result["num_threads"] == 1
    assert len(calls) == 2  # the env's backend, then the ceiling's
    env_calls, ceiling_calls = calls.values()
    assert len(env_calls) == len(ceiling_calls) > 0
    for (env_state, env_ctrl, env_substeps, _), (state, ctrl, substeps, _) in zip(env_calls, ceiling_calls):
        np.testing.assert_array_equal(state, env_state)
        np.testing.assert_array_equal(ctrl, env_ctrl)
        assert substeps == env_substeps == 10
    env_steps = 4 * len(env_calls)
    env_seconds = env_steps / result["env_steps_per_s"]
    ceiling_seconds = env_steps / result["physics_ceiling_steps_per_s"]
    assert env_seconds + ceiling_seconds == pytest.approx(result["seconds"], rel=1e-9)
    assert env_seconds >= 0.5  # the env half of the 1 s budget, slice by slice
    # the ceiling's time is its physics calls (plus copying states in); the env's time is more than its physics
    ceiling_physics = sum(c[3] for c in ceiling_calls)
    assert ceiling_physics <= ceiling_seconds <= 1.25 * ceiling_physics + 0.01
    env_physics = sum(c[3] for c in env_calls)
    assert env_seconds > env_physics and 0.5 < env_physics / ceiling_physics < 2.0  # the same work, twice
    assert 0.2 < result["ratio"] < 1.25  # the env does the ceiling's physics and more (machine noise aside)
