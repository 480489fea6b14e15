import json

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


def test_bench_env_json(capsys):
    code, out, _ = _run(capsys, "bench", "env", "--tasks", "mouse-lift", "--num-envs", "4", "--seconds", "1", "--json")
    result = json.loads(out)
    assert code == 0
    assert result["env_steps_per_s"] > 0 and result["physics_ceiling_steps_per_s"] > 0
    assert result["ratio"] == pytest.approx(result["env_steps_per_s"] / result["physics_ceiling_steps_per_s"])
