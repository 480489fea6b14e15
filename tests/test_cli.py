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


def test_play_trace_follows_the_reference_step_by_step_and_names_the_missed_steps(capsys, tmp_path):
    """--trace: one CSV row per step; kinematic, every step within the success distance and the heights equal the
    reference's; with zero action on a lift the object stays on the table and the missed steps are named."""
    import csv

    from myodex.render import missed_steps

    path = tmp_path / "trace.csv"
    code, out, _ = _run(capsys, "play", "duck-lift", "--kinematic", "--trace", str(path))
    rows = list(csv.DictReader(path.open()))
    assert code == 0 and len(rows) == 67 and [int(r["step"]) for r in rows] == list(range(1, 68))
    assert all(r["within"] == "True" for r in rows) and "outside the success distance: 0, steps none" in out
    heights = np.array([[float(r["object_height_cm"]), float(r["target_height_cm"])] for r in rows])
    np.testing.assert_allclose(heights[:, 0], heights[:, 1], atol=0.01)
    assert heights[:, 1].max() > 5  # the duck goes up along its reference
    # in the hand since the duck is first 2 cm up: blank before; the demonstration holds it within 15 degrees
    first_lifted = next(i for i, h in enumerate(heights[:, 0]) if h >= 2.0)
    assert all(r["in_hand_rotation_deg"] == "" for r in rows[:first_lifted])
    turned = np.array([float(r["in_hand_rotation_deg"]) for r in rows[first_lifted:]])
    assert turned[0] == 0.0 and 1.0 < turned.max() < 15.0
    assert all(r["digits_on_object"] == "" for r in rows)  # kinematic playback simulates no contact
    code, out, _ = _run(capsys, "play", "duck-lift", "--trace", str(path))
    rows = list(csv.DictReader(path.open()))
    lifted = [int(r["step"]) for r in rows if float(r["target_height_cm"]) > 2]
    assert code == 0 and all(r["within"] == "False" for r in rows if int(r["step"]) in lifted[5:])
    assert all(float(r["object_height_cm"]) < 2 for r in rows)
    assert all(r["in_hand_rotation_deg"] == "" for r in rows)  # never lifted: nothing held to turn
    touching = [r["digits_on_object"].split("+") for r in rows if r["digits_on_object"]]
    assert touching and all(set(t) <= {"thumb", "index", "middle", "ring", "little"} for t in touching)
    assert "thumb" in touching[0]  # the pre-grasp's thumb is on the duck from the first step
    runs = missed_steps([{"step": int(r["step"]), "within": r["within"] == "True"} for r in rows])
    assert runs and f"steps {runs[0][0]}-{runs[0][1]}" in out
    assert missed_steps([{"step": s, "within": s in (3, 4, 7)} for s in range(1, 10)]) == [(1, 2), (5, 6), (8, 9)]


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
