import dataclasses
import json
import signal
import subprocess
import sys
import time
import types
import zipfile

import numpy as np
import pytest

from myodex.env import EnvConfig, TrackingBatch
from myodex.physics import PhysicsConfig
from myodex.rl import CheckpointError, ConfigMismatchError, PPOConfig, RunDirectory, TrainConfig, TrainedPolicy, evaluate, train
from myodex.overrides import apply_overrides
from myodex.rl.config import OffPolicyConfig, config_differences
from myodex.rl.evaluation import MODES
from myodex.rl.run_dir import METRIC_COLUMNS, resolve_checkpoint
from myodex.tasks import get_task, resolve_tasks
from pngcheck import read_png

TASKS = "mouse-lift,cylindersmall-lift"
TINY_PPO = PPOConfig(samples_per_iteration=64, batch_size=32, n_epochs=2)


def _tiny(iterations=2, **overrides):
    options = dict(tasks=TASKS, iterations=iterations, num_envs=4, eval_every=1, eval_episodes=1, checkpoint_every=1,
                   ppo=TINY_PPO)
    options.update(overrides)
    return TrainConfig(**options)


@pytest.fixture(scope="module")
def trained_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("run")
    train(_tiny(), run_dir, progress=False)
    return run_dir


# ---------------------------------------------------------------------------- configuration
def test_paper_defaults():
    ppo = PPOConfig()
    assert (ppo.samples_per_iteration, ppo.gamma, ppo.gae_lambda, ppo.vf_coef, ppo.ent_coef, ppo.clip_range,
            ppo.batch_size, ppo.n_epochs, ppo.policy_layers, ppo.value_layers) == (
        4096, 0.95, 0.95, 0.5, 0.001, 0.2, 256, 5, (256, 128), (256, 128))
    assert TrainConfig(tasks="myodex14").n_steps == 128


def test_overrides_are_typed_and_bad_keys_are_named():
    ppo = apply_overrides(PPOConfig(), ["learning_rate=3e-4", "policy_layers=64,32", "normalize_observations=false"])
    assert ppo.learning_rate == 3e-4 and ppo.policy_layers == (64, 32) and ppo.normalize_observations is False
    with pytest.raises(ValueError, match="learning_rate"):
        apply_overrides(PPOConfig(), ["learnig_rate=1"])
    with pytest.raises(ValueError, match="expects int"):
        apply_overrides(PPOConfig(), ["batch_size=big"])


def test_num_envs_must_divide_the_iteration():
    with pytest.raises(ValueError, match="--num-envs"):
        TrainConfig(tasks="mouse-lift", num_envs=30)


def test_config_round_trip_and_differences():
    config = _tiny(env=EnvConfig(target_lookahead=(0, 2)))
    data = config.to_dict()
    assert TrainConfig.from_dict(json.loads(json.dumps(data))) == config
    assert data["task_names"] == ["mouse-lift", "cylindersmall-lift"] and "myodex_version" in data
    changed = _tiny(iterations=9, seed=3, ppo=PPOConfig(samples_per_iteration=64, batch_size=16, n_epochs=2)).to_dict()
    assert config_differences(_tiny().to_dict(), changed) == ["ppo.batch_size", "seed"]  # iterations may grow


def test_a_resume_may_add_milestone_checkpoints_but_not_drop_one(tmp_path):
    """A long run's milestones (--checkpoint-at) follow the budget it is finally called at: a resume adds them, and
    the added one is kept past pruning; dropping one is refused (pruning would delete its checkpoint)."""
    train(_tiny(iterations=2, keep_checkpoints=1, checkpoint_at=(1,)), tmp_path, progress=False)
    train(_tiny(iterations=4, keep_checkpoints=1, checkpoint_at=(1, 3)), tmp_path, progress=False)
    run = RunDirectory(tmp_path)
    kept = set(run.checkpoints())
    assert {1, 3, 4} <= kept and kept - {1, 3, 4} <= {run.best()["iteration"]}  # 2 pruned unless it is the best
    assert json.loads(run.config_path.read_text())["checkpoint_at"] == [1, 3]
    with pytest.raises(ConfigMismatchError, match=r"checkpoint_at: run has \(1, 3\), now \(3,\)"):
        train(_tiny(iterations=5, keep_checkpoints=1, checkpoint_at=(3,)), tmp_path, progress=False)
    # the same rule for the job `myodex train` stores beside it (run.json)
    from myodex.experiments.jobs import TrainJob, store_job
    store_job(tmp_path, TrainJob(_tiny(checkpoint_at=(1,))))
    store_job(tmp_path, TrainJob(_tiny(checkpoint_at=(1, 3))))
    with pytest.raises(ConfigMismatchError, match="config.checkpoint_at"):
        store_job(tmp_path, TrainJob(_tiny(checkpoint_at=(3,))))


# ---------------------------------------------------------------------------- the run directory
def test_run_directory_contract(trained_run):
    run = RunDirectory(trained_run)
    config = json.loads(run.config_path.read_text())
    assert config["seed"] == 0 and config["myodex_version"] and config["task_names"] == TASKS.split(",")
    rows = run.read_metrics()
    keys = [(r["iteration"], r["task"], r["mode"]) for r in rows]
    assert keys == [(it, task, mode) for it in (0, 1, 2) for mode in MODES for task in TASKS.split(",")]
    assert list(rows[0]) == list(METRIC_COLUMNS)
    assert all(r["samples"] == 64 * r["iteration"] for r in rows)
    assert sorted(run.checkpoints()) == [1, 2]
    assert run.latest_checkpoint() == run.checkpoint_path(2)
    assert any(p.name.startswith("events.out.tfevents") for p in run.tensorboard_dir.rglob("*"))


def _mean_deterministic_success(run: RunDirectory) -> dict[int, float]:
    by_iteration: dict[int, list[float]] = {}
    for row in run.read_metrics():
        if row["mode"] == "deterministic":
            by_iteration.setdefault(row["iteration"], []).append(row["success"])
    return {it: float(np.mean(s)) for it, s in by_iteration.items()}


def test_best_checkpoint_is_the_highest_evaluation_and_survives_pruning(tmp_path):
    run = RunDirectory(tmp_path)
    run.checkpoint_dir.mkdir(parents=True)
    for it in (1, 2, 3, 4):
        run.checkpoint_path(it).write_bytes(b"x")
    assert run.mark_best(1, 0.6) and not run.mark_best(2, 0.6) and not run.mark_best(3, 0.2)  # ties keep the earlier
    run.mark_latest(4, keep=1, milestones=())
    assert sorted(run.checkpoints()) == [1, 4]  # 2 and 3 pruned, the best kept
    assert run.mark_best(4, 0.9)
    run.checkpoint_path(5).write_bytes(b"x")
    run.mark_latest(5, keep=1, milestones=())
    assert sorted(run.checkpoints()) == [4, 5]  # the old best is an ordinary checkpoint again
    run.best_path.write_text("{")
    with pytest.raises(CheckpointError, match="best.json: unreadable"):
        run.best()

    # In training: best.json follows the evaluations, kept with keep_checkpoints=1, resolvable as RUN/best, and a
    # resume re-checks the resumed iteration (a kill between its checkpoint and best.json).
    trained = tmp_path / "trained"
    train(_tiny(iterations=2, keep_checkpoints=1), trained, progress=False)
    trained_run = RunDirectory(trained)
    scores = _mean_deterministic_success(trained_run)
    best = trained_run.best()
    assert best["success"] == max(scores[1], scores[2])
    assert best["iteration"] == (1 if scores[1] >= scores[2] else 2)
    assert resolve_checkpoint(trained / "best") == trained_run.checkpoint_path(best["iteration"])
    assert resolve_checkpoint(trained) == trained_run.checkpoint_path(2)
    trained_run.best_path.write_text(json.dumps({"iteration": 1, "file": "iter_1.zip", "success": -1.0}))
    train(_tiny(iterations=3, keep_checkpoints=1), trained, progress=False)
    scores = _mean_deterministic_success(trained_run)
    best = trained_run.best()
    assert best["success"] == max(scores[2], scores[3])
    assert best["iteration"] == (2 if scores[2] >= scores[3] else 3) and trained_run.checkpoint_path(best["iteration"]).exists()
    RunDirectory(tmp_path / "fresh").prepare(_tiny().to_dict())
    with pytest.raises(CheckpointError, match="no best checkpoint yet"):
        resolve_checkpoint(tmp_path / "fresh" / "best")


def test_stop_at_success_ends_at_the_first_evaluation_that_reaches_it_and_stays_stopped(tmp_path):
    with pytest.raises(ValueError, match="in \\(0, 1\\]"):
        _tiny(stop_at_success=1.5)
    with pytest.raises(ValueError, match="--eval-every > 0"):
        _tiny(stop_at_success=0.5, eval_every=0)
    # any S > 0 stops it: the held objects rest on their start for part of each reference, so S > 0 at once
    config = _tiny(tasks="mouse-lift", iterations=6, eval_every=1, checkpoint_every=6, stop_at_success=1e-9)
    result = train(config, tmp_path, progress=False)
    run = RunDirectory(tmp_path)
    scores = _mean_deterministic_success(run)
    assert result.stopped and result.iteration == 1 and scores[1] > 0
    assert sorted(scores) == [0, 1] and sorted(run.checkpoints()) == [1]  # checkpointed where it stopped
    rows = len(run.read_metrics())
    again = train(config, tmp_path, progress=False)  # the same command: still stopped, nothing re-evaluated
    assert again.stopped and again.iteration == 1 and len(run.read_metrics()) == rows
    # the stopping rule may change on resume: with an unmet lifted S it trains on (mouse-lift's first
    # evaluation tracks none of its lifted frames), without any rule to its budget
    assert [r["lifted_success"] for r in run.read_metrics() if r["mode"] == "deterministic"][-1] == 0
    assert train(dataclasses.replace(config, iterations=2, stop_at_lifted_success=0.5), tmp_path, progress=False).iteration == 2
    with pytest.raises(ValueError, match="stop_at_lifted_success is a deterministic S"):
        _tiny(stop_at_lifted_success=0)
    assert train(dataclasses.replace(config, stop_at_success=None), tmp_path, progress=False).iteration == 6


def test_cli_train_stops_at_success(tmp_path, capsys):
    from myodex.cli import main

    assert main(["train", "--tasks", "mouse-lift", "--iterations", "4", "--stop-at-success", "1e-9", "--num-envs", "4",
                 "--eval-episodes", "1", "--eval-every", "1", "--ppo", "samples_per_iteration=64", "--ppo",
                 "batch_size=32", "--run-dir", str(tmp_path / "run"), "--no-progress"]) == 0
    assert "1 iterations (64 samples, stopped at det S >= 1e-09)" in capsys.readouterr().out


def test_resume_continues_without_losing_or_duplicating_rows(tmp_path):
    train(_tiny(iterations=2, checkpoint_every=2), tmp_path, progress=False)
    run = RunDirectory(tmp_path)
    # What a kill between the metrics append and the checkpoint of iteration 3 leaves behind:
    rows_per_evaluation = len(MODES) * len(TASKS.split(","))
    run.append_metrics([{**r, "iteration": 3, "samples": 192} for r in run.read_metrics()[-rows_per_evaluation:]])
    with open(run.metrics_path, "a") as handle:
        handle.write("3,192,mouse-lift,determ")  # a row cut mid-write
    result = train(_tiny(iterations=4, checkpoint_every=2), tmp_path, progress=False)
    assert result.iteration == 4
    keys = [(r["iteration"], r["task"], r["mode"]) for r in run.read_metrics()]
    assert len(keys) == len(set(keys)) == 5 * rows_per_evaluation
    assert sorted({k[0] for k in keys}) == [0, 1, 2, 3, 4]
    policy = TrainedPolicy.load(tmp_path)
    assert policy.iteration == 4 and policy.model.num_timesteps == 4 * 64


def test_resume_with_another_config_names_the_keys(trained_run):
    with pytest.raises(ConfigMismatchError, match=r"seed: run has 0, now 5.*ppo.ent_coef|ppo.ent_coef.*seed"):
        train(_tiny(seed=5, ppo=PPOConfig(samples_per_iteration=64, batch_size=32, n_epochs=2, ent_coef=0.01)),
              trained_run, progress=False)


def test_a_run_from_an_older_version_resumes_when_only_new_defaulted_fields_are_missing(tmp_path):
    train(_tiny(iterations=1, eval_every=0), tmp_path, progress=False)
    stored = json.loads((tmp_path / "config.json").read_text())
    del stored["reset_log_std"], stored["ppo"]["clip_observations"]  # fields an older myodex did not write
    (tmp_path / "config.json").write_text(json.dumps(stored))
    assert train(_tiny(iterations=2, eval_every=0), tmp_path, progress=False).iteration == 2


@pytest.mark.parametrize("learner", ["ppo", "sac"])
def test_kill_9_loses_at_most_the_work_since_the_last_checkpoint(tmp_path, learner):
    """PPO resumes from its checkpoint; SAC from its checkpoint and the replay buffer beside it (or, killed between
    the two writes, by refilling the buffer): either way the rows are whole and unique and the run finishes."""
    command = [sys.executable, "-m", "myodex", "train", "--tasks", "mouse-lift", "--iterations", "40", "--num-envs", "4",
               "--run-dir", str(tmp_path), "--eval-every", "1", "--eval-episodes", "1", "--checkpoint-every", "1",
               "--ppo", "samples_per_iteration=32", "--ppo", "batch_size=32", "--ppo", "n_epochs=1", "--no-progress"]
    if learner == "sac":
        command += ["--recipe", "sac-shaped"] + [a for o in OFF_POLICY_TINY for a in ("--off-policy", o)]
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    run = RunDirectory(tmp_path)
    deadline = time.time() + 60
    while time.time() < deadline and len(run.checkpoints()) < 2:
        time.sleep(0.05)
    time.sleep(0.3)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert len(run.checkpoints()) >= 1, process.stderr.read().decode()
    resumed = subprocess.run(command[:7] + ["6"] + command[8:], capture_output=True, text=True)
    assert resumed.returncode == 0, resumed.stderr
    keys = [(r["iteration"], r["task"], r["mode"]) for r in run.read_metrics()]
    assert len(keys) == len(set(keys))
    assert sorted({k[0] for k in keys}) == list(range(7))
    policy = TrainedPolicy.load(tmp_path)
    assert policy.iteration == 6 and policy.header["config"]["algorithm"] == learner
    if learner == "sac":
        assert [p.name for p in tmp_path.glob("replay_buffer_iter_*")] == ["replay_buffer_iter_6.pkl"]


# ---------------------------------------------------------------------------- checkpoints
def test_corrupt_checkpoints_name_the_file(tmp_path, trained_run):
    garbage = tmp_path / "iter_7.zip"
    garbage.write_bytes(b"not a zip at all")
    with pytest.raises(CheckpointError, match="iter_7.zip.*corrupt"):
        TrainedPolicy.load(garbage)
    good = RunDirectory(trained_run).checkpoint_path(2).read_bytes()
    truncated = tmp_path / "iter_8.zip"
    truncated.write_bytes(good[: len(good) // 2])
    with pytest.raises(CheckpointError, match="iter_8.zip"):
        TrainedPolicy.load(truncated)
    foreign = tmp_path / "iter_9.zip"
    with zipfile.ZipFile(foreign, "w") as zf:
        zf.writestr("something.txt", "hello")
    with pytest.raises(CheckpointError, match="iter_9.zip: not a myodex checkpoint"):
        TrainedPolicy.load(foreign)
    with pytest.raises(CheckpointError, match="no checkpoint yet"):
        TrainedPolicy.load(tmp_path)


def test_checkpoint_holds_policy_optimizer_and_normalisation(trained_run):
    policy = TrainedPolicy.load(trained_run)
    assert policy.stats.enabled and policy.stats.count > 64 * 2
    assert policy.model.policy.optimizer.state_dict()["state"], "optimizer state must be saved"
    assert policy.train_config == _tiny()


def test_a_policy_is_labelled_by_its_run_and_iteration(trained_run):
    """Synergy analysis and benchmarks name a checkpoint RUN@ITERATION; a shipped file by its own name."""
    policy = TrainedPolicy.load(trained_run)
    assert policy.label == f"{trained_run.name}@{policy.iteration}"
    from myodex import load_prior

    assert load_prior("duck-lift-expert").label == "duck-lift-expert@70"


def test_incompatible_env_is_a_clear_error(trained_run):
    policy = TrainedPolicy.load(trained_run)
    with pytest.raises(ValueError, match="observes 110 floats"):
        evaluate(policy, resolve_tasks("mouse-lift"), episodes=1, env_config=EnvConfig(target_lookahead=(0,)))


def test_initial_policy_mean_is_the_pregrasp_hold(tmp_path):
    from myodex.rl.algorithms import build_model
    from myodex.rl.training import make_training_env

    model = build_model(make_training_env(_tiny()), _tiny())
    assert np.all(model.policy.action_net.bias.detach().numpy() == 0.0)
    assert np.exp(model.policy.log_std.detach().numpy()) == pytest.approx(np.full(45, np.exp(-1.6)), rel=1e-6)


def test_target_kl_stops_an_update_after_its_first_epoch_that_moves_too_far():
    from myodex.rl.algorithms import build_model
    from myodex.rl.training import make_training_env

    epochs = {}
    for target_kl in (None, 1e-12):
        config = _tiny(iterations=1, ppo=dataclasses.replace(TINY_PPO, target_kl=target_kl))
        model = build_model(make_training_env(config), config)
        model.learn(total_timesteps=64, progress_bar=False)
        epochs[target_kl] = model._n_updates
    assert epochs == {None: TINY_PPO.n_epochs, 1e-12: 1}
    with pytest.raises(ValueError, match="target_kl must be > 0"):
        PPOConfig(target_kl=0.0)


def test_task_advantage_normalisation_gives_every_task_unit_scale_in_the_update():
    from myodex.rl.algorithms import build_model, standardise_advantages_by_task
    from myodex.rl.training import _TrainingMonitor, make_training_env

    advantages = np.array([[30.0, -10.0, 0.3, 0.1], [-20.0, 40.0, -0.2, 0.0]])
    standardise_advantages_by_task(advantages, ["a", "a", "b", "b"])
    for columns in (advantages[:, :2], advantages[:, 2:]):
        assert columns.mean() == pytest.approx(0.0, abs=1e-12) and columns.std() == pytest.approx(1.0)
    constant = np.full((2, 2), 5.0)
    standardise_advantages_by_task(constant, ["a", "a"])
    assert np.all(constant == 0.0)

    scales = {}
    for mode in ("batch", "task"):  # the hook runs inside training, on the rollout the update then uses
        config = _tiny(iterations=1, ppo=dataclasses.replace(TINY_PPO, advantage_normalization=mode))
        env = make_training_env(config)
        model = build_model(env, config)
        model.learn(total_timesteps=64, callback=_TrainingMonitor(None, config), progress_bar=False)
        tasks = np.array([task.name for task in env.venv.env_tasks])
        advantages = model.rollout_buffer.advantages.reshape(len(tasks), -1).T  # SB3 flattened it env-major
        scales[mode] = [advantages[:, tasks == name].std() for name in dict.fromkeys(tasks)]
    assert scales["task"] == pytest.approx([1.0, 1.0])
    assert scales["batch"] != pytest.approx([1.0, 1.0])
    with pytest.raises(ValueError, match="advantage_normalization must be one of"):
        PPOConfig(advantage_normalization="global")
    with pytest.raises(ValueError, match="standardises PPO's advantages; sac has none"):
        _tiny(algorithm="sac", ppo=dataclasses.replace(TINY_PPO, advantage_normalization="task"))


def test_a_resume_continues_the_grasp_curriculum_where_the_checkpoint_left_it(tmp_path):
    from myodex.rl.training import _resume_or_build

    env = EnvConfig(grasp_init=0.5, grasp_target="synthesised", grasp_levels=4, grasp_schedule="frontier")
    config = _tiny(iterations=1, env=env)
    train(config, tmp_path, progress=False)
    run = RunDirectory(tmp_path)
    path = run.latest_checkpoint()

    def rewrite_curriculum(competence):
        with zipfile.ZipFile(path) as zf:
            entries = {name: zf.read(name) for name in zf.namelist()}
        header = json.loads(entries["checkpoint.json"])
        assert np.shape(header["grasp_curriculum"]) == (2, 4)  # tasks x levels, saved with the policy
        header["grasp_curriculum"] = competence
        entries["checkpoint.json"] = json.dumps(header).encode()
        with zipfile.ZipFile(path, "w") as zf:
            for name, data in entries.items():
                zf.writestr(name, data)

    mastered = [[0.0, 0.6, 0.9, 0.9], [0.0, 0.0, 0.2, 0.7]]
    rewrite_curriculum(mastered)
    batch = _resume_or_build(dataclasses.replace(config, iterations=2), run).env.venv.batch
    assert batch.curriculum.competence.tolist() == mastered
    assert batch.grasp_frontier() == {"mouse-lift": 0.5, "cylindersmall-lift": 1.0}  # levels 1/4..4/4: not the full grasp
    rewrite_curriculum([[0.0] * 3] * 2)
    with pytest.raises(CheckpointError, match=r"grasp curriculum of shape \(2, 3\).*does not fit this run's \(2, 4\)"):
        _resume_or_build(dataclasses.replace(config, iterations=2), run)


# ---------------------------------------------------------------------------- evaluation
def test_evaluation_is_reproducible_and_modes_differ(trained_run):
    policy = TrainedPolicy.load(trained_run)
    tasks = resolve_tasks(TASKS)
    first = evaluate(policy, tasks, episodes=2, seed=3)
    assert [(r["task"], r["mode"]) for r in first] == [(t, m) for m in MODES for t in TASKS.split(",")]
    assert first == evaluate(policy, tasks, episodes=2, seed=3)
    alone = evaluate(policy, tasks, episodes=2, seed=3, modes=("deterministic",))
    for in_batch, single in zip(first, alone):  # torch's float32 matmul rounds by batch size: ~1e-9 here
        assert single == {k: pytest.approx(v, rel=1e-5) if isinstance(v, float) else v for k, v in in_batch.items()}
    assert first[0]["return"] != first[2]["return"]


def test_deterministic_action_is_the_normalised_policy_mean(trained_run):
    policy = TrainedPolicy.load(trained_run)
    batch = TrackingBatch([get_task("mouse-lift")], policy.train_config.env)
    observation = batch.observe()
    expected, _ = policy.model.predict(policy.stats.normalize(observation), deterministic=True)
    np.testing.assert_allclose(policy.act(observation, True, np.random.default_rng(0)), expected, atol=1e-6)


def test_object_position_noise_moves_every_derived_feature_and_nothing_else():
    task = get_task("mouse-lift")
    clean, noisy = TrackingBatch([task], seed=0), TrackingBatch([task], EnvConfig(object_position_noise=0.05), seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (1, 45))
    a, b = clean.step(actions), noisy.step(actions)
    s = clean.layout.slices
    shift = b.observation[0, s["object_pos"]] - a.observation[0, s["object_pos"]]
    assert 0.01 < np.linalg.norm(shift) < 0.5
    np.testing.assert_allclose(b.observation[0, s["hand_to_object"]] - a.observation[0, s["hand_to_object"]], shift, atol=1e-5)
    np.testing.assert_allclose(b.observation[0, s["target_pos_error_5"]] - a.observation[0, s["target_pos_error_5"]], -shift, atol=1e-5)
    np.testing.assert_allclose(b.observation[0, s["hand_qpos"]], a.observation[0, s["hand_qpos"]])
    assert a.reward[0] == b.reward[0]


# ---------------------------------------------------------------------------- CLI
def test_cli_eval_json_plot_and_render(trained_run, tmp_path, capsys):
    from myodex.cli import main

    assert main(["eval", str(trained_run), "--tasks", "mouse-lift", "--episodes", "1", "--json", "--obs-noise-mm", "10"]) == 0
    rows = json.loads(capsys.readouterr().out)
    assert len(rows) == 1 and {"task", "success", "object_error", "orientation_error", "solved"} <= set(rows[0])
    assert main(["plot", str(trained_run), "--out", str(tmp_path / "curves.png")]) == 0
    assert "curves.png" in capsys.readouterr().out
    assert read_png(tmp_path / "curves.png", (1920, 540)).std() > 10  # a complete figure, not a blank page
    video = tmp_path / "rollout.mp4"
    assert main(["render", str(trained_run), "--task", "cylindersmall-lift", "--out", str(video), "--json"]) == 0
    metrics = json.loads(capsys.readouterr().out)
    import imageio.v2 as imageio

    frames = imageio.mimread(video, memtest=False)
    assert metrics["video"] == str(video) and len(frames) == metrics["episode_length"] + 1  # the start, then every step
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).max() > 50  # the rollout moved something
    assert main(["eval", str(tmp_path / "missing.zip")]) == 2
    assert "missing.zip: no such checkpoint" in capsys.readouterr().err


def test_render_and_synergies_use_the_evaluation_protocol_not_the_training_starts(tmp_path, capsys):
    """A policy trained with reference-state init on every reset and a light object is rendered and
    analysed from t = 0 at the pre-grasp with the real weight, as it is evaluated: render's episode
    is evaluate's deterministic episode."""
    from myodex.analysis.synergy import record_activations
    from myodex.cli import main

    env = dataclasses.replace(EnvConfig(), reference_init=1.0, init_qpos_noise=0.02, object_weight=0.2,
                              object_weight_samples=10**6)
    protocol = env.for_evaluation(0.01)
    assert (protocol.reference_init, protocol.init_qpos_noise, protocol.object_weight, protocol.object_weight_samples,
            protocol.object_position_noise) == (0.0, 0.0, 1.0, 0, 0.01)
    train(_tiny(iterations=1, tasks="mouse-lift", env=env), tmp_path, progress=False)
    policy = TrainedPolicy.load(tmp_path)
    [evaluated] = evaluate(policy, resolve_tasks("mouse-lift"), episodes=1, modes=("deterministic",))
    assert main(["render", str(tmp_path), "--task", "mouse-lift", "--out", str(tmp_path / "v.mp4"), "--json"]) == 0
    rendered = json.loads(capsys.readouterr().out)
    assert rendered["success"] == evaluated["success"] and rendered["episode_length"] == evaluated["episode_length"]
    assert rendered["object_error"] == pytest.approx(evaluated["object_error"])
    activations = record_activations(policy, get_task("mouse-lift"), rollouts=2)
    assert activations.shape[1] == 2 * evaluated["episode_length"]  # whole episodes from t = 0, not RSI remainders


@pytest.mark.slow
def test_single_task_training_improves_the_return(tmp_path):
    """About 25 minutes on 2 cores: 60 paper-size iterations on one lift task."""
    config = TrainConfig(tasks="mouse-lift", iterations=60, eval_every=60, checkpoint_every=60,
                         ppo=PPOConfig(learning_rate=1e-4))
    train(config, tmp_path, progress=False)
    rows = [r for r in RunDirectory(tmp_path).read_metrics() if r["mode"] == "deterministic"]
    assert rows[-1]["return"] > rows[0]["return"]


def test_deterministic_episodes_repeat_exactly_so_they_run_once(trained_run):
    policy = TrainedPolicy.load(trained_run)
    tasks = resolve_tasks("mouse-lift")
    rows = evaluate(policy, tasks, episodes=3, seed=1)
    assert [(r["mode"], r["episodes"]) for r in rows] == [("deterministic", 1), ("stochastic", 3), ("expected", 1)]
    # a policy trained with start-posture noise is still evaluated from the exact pre-grasp (the paper's protocol) ...
    start_noise = EnvConfig(init_qpos_noise=0.01)
    rows = evaluate(policy, tasks, episodes=3, seed=1, env_config=start_noise, modes=("deterministic",))
    assert rows[0]["episodes"] == 1
    assert rows[0]["success"] == evaluate(policy, tasks, episodes=1, seed=1, modes=("deterministic",))[0]["success"]
    # ... while observation noise makes every episode different
    rows = evaluate(policy, tasks, episodes=3, seed=1, modes=("deterministic",), object_position_noise_mm=2.0)
    assert rows[0]["episodes"] == 3


def test_distilled_student_imitates_its_experts_and_is_an_ordinary_checkpoint(trained_run, tmp_path):
    from myodex.rl.config import DistillConfig
    from myodex.rl.distill import distill

    config = DistillConfig(experts=(str(trained_run),), samples_per_expert=400, epochs=3, num_envs=8, eval_episodes=1)
    result = distill(config, tmp_path / "student", progress=False)
    data = np.load(tmp_path / "student" / "dataset" / "expert_0.npz")
    assert data["observations"].shape == (400, 110) and data["actions"].shape == (400, 45)
    assert set(data["task"]) == set(TASKS.split(","))
    expert = TrainedPolicy.load(trained_run)
    mean, _ = expert.distribution(data["observations"][:16])
    np.testing.assert_allclose(data["actions"][:16], np.clip(mean, -1, 1), atol=1e-5)  # labels are the mean action
    student = TrainedPolicy.load(tmp_path / "student")
    losses = student.header["bc_loss"]
    assert len(losses) == 3 and losses[-1] < losses[0]
    assert student.iteration == 0 and student.train_config.tasks == TASKS
    assert result.final_metrics and {r["task"] for r in result.final_metrics} == set(TASKS.split(","))
    again = distill(config, tmp_path / "student", progress=False)  # a finished student is returned, not redone
    assert again.checkpoint == result.checkpoint and again.final_loss == pytest.approx(losses[-1])


def test_finetune_starts_from_the_prior(trained_run, tmp_path):
    import dataclasses

    config = dataclasses.replace(_tiny(iterations=1, eval_every=0), tasks="mouse-lift", init_from=str(trained_run),
                                 reset_log_std=True)
    train(config, tmp_path, progress=False)
    prior = TrainedPolicy.load(trained_run)
    tuned = TrainedPolicy.load(tmp_path)
    assert tuned.stats.count > prior.stats.count  # normalisation continued from the prior's statistics
    before = prior.model.policy.state_dict()["mlp_extractor.policy_net.0.weight"]
    after = tuned.model.policy.state_dict()["mlp_extractor.policy_net.0.weight"]
    assert (after - before).abs().max() < 0.05  # one small update away from the prior, not a fresh init
    assert json.loads((tmp_path / "config.json").read_text())["init_from"] == str(trained_run)


def test_reset_action_mean_starts_the_tuned_policy_at_action_zero_on_the_prior_s_features(trained_run, tmp_path):
    import dataclasses

    import torch

    from myodex.rl.algorithms import build_model
    from myodex.rl.training import initialise_from_prior, make_training_env

    config = dataclasses.replace(_tiny(iterations=1, eval_every=0), tasks="mouse-lift", init_from=str(trained_run),
                                 reset_action_mean=True)
    env = make_training_env(config)
    model = build_model(env, config)
    initialise_from_prior(model, env, config, tmp_path)
    prior_policy = TrainedPolicy.load(trained_run).model.policy
    prior, tuned = prior_policy.state_dict(), model.policy.state_dict()
    observations = torch.randn(16, env.observation_space.shape[0])
    with torch.no_grad():
        mean = model.policy.get_distribution(observations).distribution.mean
        prior_mean = prior_policy.get_distribution(observations).distribution.mean
    assert torch.count_nonzero(mean) == 0 and torch.count_nonzero(prior_mean) > 0  # action 0 everywhere, unlike the prior
    for name in ("mlp_extractor.policy_net.0.weight", "mlp_extractor.value_net.0.weight", "value_net.weight", "log_std"):
        torch.testing.assert_close(tuned[name], prior[name])  # features, critic and exploration are the prior's
    with pytest.raises(ValueError, match="reset_action_mean zeroes a prior"):
        dataclasses.replace(config, init_from=None)
    env.close()


def test_finetune_takes_one_task_or_a_set(trained_run):
    """The paper fine-tunes on one task; a set continues a prior on several (e.g. under another schedule)."""
    from myodex.experiments.jobs import FinetuneJob, finetune_config
    from myodex.tasks import UnknownTaskError

    one = finetune_config(FinetuneJob(prior=str(trained_run), task="mouse-lift", iterations=1))
    several = finetune_config(FinetuneJob(prior=str(trained_run), task="duck-lift,mouse-lift", iterations=1,
                                          ppo=("log_std_decay_samples=1000",)))
    assert (one.tasks, one.task_count) == ("mouse-lift", 1)
    assert (several.tasks, several.task_count) == ("duck-lift,mouse-lift", 2)
    assert several.ppo.log_std_decay_samples == 1000 and several.init_from == one.init_from  # the prior's latest
    with pytest.raises(UnknownTaskError, match="duck-lfit"):
        finetune_config(FinetuneJob(prior=str(trained_run), task="duck-lfit,mouse-lift", iterations=1))


# ---------------------------------------------------------------------------- recipes
def test_recipes_resolve_list_and_are_recorded(tmp_path, capsys):
    from myodex.cli import main
    from myodex.rl.recipes import DEFAULT_RECIPES, RECIPES, default_recipe, get_recipe
    from myodex.robots import ROBOTS

    assert get_recipe("paper").env_config() == EnvConfig() and get_recipe("paper").ppo_config() == PPOConfig()
    exact = get_recipe("paper-myosuite").env_config()
    assert exact.physics == PhysicsConfig.myosuite()
    assert exact.pregrasp == "shipped"
    shaped = get_recipe("shaped-harder")
    assert shaped.env_config().reference_init == 0.5 and shaped.ppo_config().n_epochs == 10
    with pytest.raises(ValueError, match="unknown recipe 'nope'"):
        get_recipe("nope")
    assert main(["recipes", "--json"]) == 0
    listed = json.loads(capsys.readouterr().out)
    assert {r["name"] for r in listed} == set(RECIPES)
    assert sorted(robot for r in listed for robot in r["default_for"]) == sorted(ROBOTS)  # one default per robot
    assert default_recipe() == DEFAULT_RECIPES["myohand"]
    assert default_recipe(["effort_scale=0", "robot=adroit"]) == default_recipe(["robot = adroit"]) == DEFAULT_RECIPES["adroit"]
    run = tmp_path / "run"
    args = ["train", "--tasks", "mouse-lift", "--samples", "50", "--num-envs", "4", "--run-dir", str(run),
            "--eval-episodes", "1", "--ppo", "samples_per_iteration=64", "--ppo", "batch_size=32", "--no-progress",
            "--recipe", "shaped", "--env", "effort_scale=0.05"]
    assert main(args) == 0
    stored = json.loads((run / "config.json").read_text())
    assert stored["recipe"] == "shaped" and stored["env"]["reference_init"] == 0.5
    assert stored["iterations"] == 1  # 50 samples in whole iterations of 64
    assert stored["env"]["reward"]["effort_scale"] == 0.05  # the user's option on top of the recipe
    assert main(args[:-4] + ["--recipe", "paper", "--env", "effort_scale=0.05"]) == 2
    assert "recipe: run has 'shaped', now 'paper'" in capsys.readouterr().err


def test_plan_cli_writes_a_replayable_demonstration(tmp_path, capsys):
    from myodex.cli import main
    from myodex.rl.planning import Plan

    out = tmp_path / "duck.npz"
    assert main(["plan", "duck-lift", "--out", str(out), "--recipe", "start", "--quiet",
                 "--plan", "population=4", "--plan", "elites=2", "--plan", "iterations=2"]) == 0
    plan = Plan.load(out)
    task = get_task("duck-lift")
    assert plan.actions.shape == (task.horizon, 45) and plan.rollouts == 8
    replay = TrackingBatch([task], EnvConfig(**{k: v for k, v in plan.env.items() if k in ("pregrasp", "muscle_action", "arm_action_scale")}))
    for action in plan.actions:
        result = replay.step(action[None].astype(float))
        if result.terminated[0]:
            break
    assert replay.episode_metrics(0)["success"] == pytest.approx(plan.success)  # deterministic replay
    with pytest.raises(ValueError, match="not a myodex plan"):
        Plan.load(tmp_path / "missing.npz")


def test_receding_refinement_never_scores_below_its_plan_and_counts_its_samples():
    from myodex.rl.planning import PlanConfig, plan_task, refine_receding, score_sequences
    from myodex.rl.recipes import get_recipe

    task, env = get_task("duck-lift"), get_recipe("start").env_config().for_evaluation()
    config = PlanConfig(population=4, elites=2, iterations=1, receding_window=task.horizon,
                        receding_stride=task.horizon, receding_iterations=2)
    batch = TrackingBatch([task] * config.population, env, seed=0)
    still = np.zeros((task.horizon, batch.action_size))  # action 0 throughout: holds the duck at the pre-grasp
    before = score_sequences(batch, np.repeat(still[None], config.population, axis=0), config)[0][0]
    score, refined, metrics, rollouts, steps = refine_receding(batch, still, config)
    # one window over the whole episode: the zero residual is a candidate, so the refinement cannot lose
    assert score >= before and rollouts == 2 * 4 + 4 and steps == rollouts * task.horizon
    replayed = score_sequences(batch, np.repeat(refined[None], config.population, axis=0), config)[0][0]
    assert replayed == pytest.approx(score)  # the score reported is the returned plan's (deterministic batch)

    windows = dataclasses.replace(config, receding_window=10, receding_stride=30)  # windows 0-10, 30-40, 60-67
    plan = plan_task(task, env, windows)
    assert plan.samples == 4 * 67 + 2 * 4 * (10 + 40 + 67) + 4 * 67 and plan.rollouts == 4 + 3 * 2 * 4 + 4
    with pytest.raises(ValueError, match="receding_window must be 0"):
        PlanConfig(receding_window=-5)


def test_robust_plan_scores_average_noisy_copies_and_report_the_noise_free_episode():
    from myodex.rl.planning import PlanConfig, score_candidates, score_sequences
    from myodex.rl.recipes import get_recipe

    task, env = get_task("duck-lift"), get_recipe("start").env_config().for_evaluation()
    config = PlanConfig(population=2, elites=1, action_noise=0.3, noise_copies=3)
    candidates = np.zeros((2, task.horizon, 45))
    candidates[1, :, 6:] = 0.3  # a squeeze on every muscle
    score, metrics = score_candidates(TrackingBatch([task] * 6, env), candidates, config, np.random.default_rng(7))
    noise = 0.3 * np.random.default_rng(7).standard_normal((3, task.horizon, 45))
    noise[0] = 0.0
    played = np.clip(np.repeat(candidates, 3, axis=0) + np.tile(noise, (2, 1, 1)), -1, 1)
    each, each_metrics = score_sequences(TrackingBatch([task] * 6, env), played, config)
    np.testing.assert_allclose(score, each.reshape(2, 3).mean(axis=1))
    assert not np.allclose(each[0], each[1:3])  # the noise changed the copies' episodes
    clean, clean_metrics = score_sequences(TrackingBatch([task] * 2, env), candidates, config)
    assert [m["success"] for m in metrics] == [m["success"] for m in clean_metrics]  # copy 0 is noise-free
    with pytest.raises(ValueError, match="action_noise .* and noise_copies .* go together"):
        PlanConfig(action_noise=0.05)


def test_diverged_network_stops_with_a_clear_error(tmp_path, trained_run):
    import torch

    from myodex.rl.training import TrainingDiverged, _check_finite

    policy = TrainedPolicy.load(trained_run)
    with torch.no_grad():
        next(policy.model.policy.parameters()).fill_(float("nan"))
    with pytest.raises(TrainingDiverged, match=r"non-finite parameters .*last good checkpoint .*iter_2.zip"):
        _check_finite(policy.model, 3, RunDirectory(trained_run))


@pytest.mark.parametrize("stop, code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])  # Ctrl-C, a preemption
def test_ctrl_c_names_the_checkpoint_and_how_to_resume(tmp_path, stop, code):
    command = [sys.executable, "-m", "myodex", "train", "--tasks", "mouse-lift", "--iterations", "40", "--num-envs", "4",
               "--run-dir", str(tmp_path), "--eval-every", "0", "--checkpoint-every", "1",
               "--ppo", "samples_per_iteration=32", "--ppo", "batch_size=32", "--ppo", "n_epochs=1", "--no-progress"]
    # SIGINT back to its default in the child: a test run started in the background by a non-interactive
    # shell inherits SIGINT ignored, and Python then never turns it into KeyboardInterrupt.
    process = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                               preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    run = RunDirectory(tmp_path)
    deadline = time.time() + 60
    # Wait for the pointer, not the zip: a checkpoint counts once latest.json names it (the zip lands first).
    while time.time() < deadline and run.latest_checkpoint() is None:
        time.sleep(0.05)
    process.send_signal(stop)
    _, err = process.communicate(timeout=60)
    assert process.returncode == code, err
    assert "last checkpoint" in err and "run the same command again" in err and "Traceback" not in err
    assert f"myodex train --tasks mouse-lift --iterations 40 --num-envs 4 --run-dir {tmp_path} " in err  # the command


def test_runs_from_before_the_physics_options_keep_their_scene():
    """A config.json written before physics, pre-grasp repair and recipes existed (the committed
    duck-lift run) reads back as what it ran: myosuite's scene, shipped pre-grasps, the paper recipe."""
    from pathlib import Path

    stored = json.loads((Path(__file__).parents[1] / "docs/results/training/duck-lift_config.json").read_text())
    assert "physics" not in stored["env"] and "recipe" not in stored
    config = TrainConfig.from_dict(stored)
    assert config.env.physics == PhysicsConfig.myosuite() and config.env.pregrasp == "shipped"
    assert config.recipe == "paper" and config.env.muscle_action == "sigmoid"


def test_metrics_of_an_older_run_gain_the_lift_columns(tmp_path):
    import csv

    from myodex.rl.run_dir import REQUIRED_COLUMNS

    run = RunDirectory(tmp_path)
    old = {"iteration": 0, "samples": 0, "task": "duck-lift", "mode": "deterministic", "success": 0.5,
           "object_error": 0.01, "orientation_error": 0.1, "solved": False, "return": 1.0, "episode_length": 67,
           "episodes": 1, "wall_time_s": 1.0}
    with open(run.metrics_path, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=REQUIRED_COLUMNS)
        writer.writeheader()
        writer.writerow(old)
    run.append_metrics([{**old, "iteration": 1, "max_lift": 0.05, "steps_off_table": 3, "lifted_success": 0.25}])
    rows = run.read_metrics()
    assert [r["iteration"] for r in rows] == [0, 1]
    assert np.isnan(rows[0]["max_lift"]) and rows[1]["max_lift"] == 0.05 and rows[1]["lifted_success"] == 0.25
    assert run.metrics_path.read_text().splitlines()[0].split(",") == list(METRIC_COLUMNS)


def test_exploration_schedule_caps_the_policy_std(tmp_path):
    from myodex.rl.policy import TrainedPolicy
    from myodex.rl.config import log_std_ceiling

    ppo = PPOConfig(samples_per_iteration=64, batch_size=32, n_epochs=2, ent_coef=1.0,  # entropy pushes std up
                    final_log_std=-3.0, log_std_decay_samples=128)
    assert log_std_ceiling(ppo, 0, 0) == -1.6 and log_std_ceiling(ppo, 64, 0) == pytest.approx(-2.3)
    assert log_std_ceiling(ppo, 10_000, 0) == -3.0 and log_std_ceiling(PPOConfig(), 10_000, 0) is None
    assert log_std_ceiling(ppo, 1064, 1000) == pytest.approx(-2.3) and log_std_ceiling(ppo, 10_000, None) == -1.6
    with pytest.raises(ValueError, match="must not exceed log_std_init"):
        PPOConfig(final_log_std=0.0)
    train(_tiny(tasks="mouse-lift", iterations=4, eval_every=0, checkpoint_every=4, ppo=ppo), tmp_path, progress=False)
    # the last rollout started at 192 samples (cap -3.0); the update after it may raise the std, but only by
    # what 2 epochs of 2 minibatches at lr 1e-5 can move it
    log_std = TrainedPolicy.load(tmp_path / "checkpoints" / "iter_4.zip").model.policy.log_std.detach().numpy()
    assert log_std.max() < -2.99
    free = tmp_path / "free"
    train(_tiny(tasks="mouse-lift", iterations=4, eval_every=0, checkpoint_every=4,
                ppo=dataclasses.replace(ppo, final_log_std=None)),
          free, progress=False)
    assert TrainedPolicy.load(free / "checkpoints" / "iter_4.zip").model.policy.log_std.detach().numpy().min() > -1.6


def test_learning_rate_schedule_lowers_the_update_step_and_is_ppo_only(tmp_path):
    from myodex.rl.config import OffPolicyConfig, learning_rate_at
    from myodex.rl.policy import TrainedPolicy

    ppo = dataclasses.replace(TINY_PPO, learning_rate=1e-3, final_learning_rate=1e-4, lr_decay_start=64,
                              lr_decay_samples=128)
    assert [learning_rate_at(ppo, s) for s in (0, 64, 128, 192, 10_000)] == pytest.approx([1e-3, 1e-3, 5.5e-4, 1e-4, 1e-4])
    assert learning_rate_at(TINY_PPO, 10_000) == TINY_PPO.learning_rate
    with pytest.raises(ValueError, match="only lowers the learning rate"):
        dataclasses.replace(ppo, final_learning_rate=1e-2)
    with pytest.raises(ValueError, match="learning-rate schedule .* is PPO's; sac"):
        _tiny(algorithm="sac", ppo=ppo, off_policy=OffPolicyConfig())
    train(_tiny(tasks="mouse-lift", iterations=3, eval_every=0, checkpoint_every=3, ppo=ppo), tmp_path, progress=False)
    # the third rollout starts at 128 samples: its update steps at 5.5e-4 (the saved optimiser's rate)
    optimiser = TrainedPolicy.load(tmp_path / "checkpoints" / "iter_3.zip").model.policy.optimizer
    assert optimiser.param_groups[0]["lr"] == pytest.approx(5.5e-4)
    constant = tmp_path / "constant"
    train(_tiny(tasks="mouse-lift", iterations=3, eval_every=0, checkpoint_every=3,
                ppo=dataclasses.replace(ppo, final_learning_rate=None)), constant, progress=False)
    assert TrainedPolicy.load(constant / "checkpoints" / "iter_3.zip").model.policy.optimizer.param_groups[0]["lr"] == 1e-3


def test_schedules_count_each_tasks_samples_on_several_tasks(tmp_path):
    from myodex.rl.policy import TrainedPolicy

    two = _tiny(tasks="mouse-lift,duck-lift")
    assert two.task_count == 2 and two.schedule_position(1000) == 500
    assert dataclasses.replace(two, schedule_samples="run").schedule_position(1000) == 1000
    with pytest.raises(ValueError, match="schedule_samples must be one of"):
        _tiny(schedule_samples="episodes")
    # a multi-task config with a schedule written before the option counted the run's samples; one task or
    # no schedule: the same either way, read as the default (so such runs resume under today's plans)
    scheduled = dataclasses.replace(two, env=dataclasses.replace(two.env, object_weight=0.2, object_weight_samples=10))
    stored = {k: v for k, v in scheduled.to_dict().items() if k != "schedule_samples"}
    assert TrainConfig.from_dict(stored).schedule_samples == "run"
    assert TrainConfig.from_dict({**stored, "tasks": "mouse-lift", "task_names": ["mouse-lift"]}).schedule_samples == "task"
    unscheduled = {k: v for k, v in two.to_dict().items() if k != "schedule_samples"}
    assert TrainConfig.from_dict(unscheduled).schedule_samples == "task"
    from myodex.experiments.jobs import TrainJob, job_from_dict, job_to_dict  # run.json: no task_names in it
    job = job_to_dict(TrainJob(scheduled))
    del job["job"]["config"]["schedule_samples"]
    assert job_from_dict(job).config.schedule_samples == "run"
    # the exploration decay over 128 samples: the last of 4 rollouts starts at 192 samples of the run, 96 of
    # each task, so the cap there is 3/4 of the way down (-2.65) per task and at the floor (-3.0) per run
    ppo = PPOConfig(samples_per_iteration=64, batch_size=32, n_epochs=2, ent_coef=1.0,  # entropy pushes std up
                    final_log_std=-3.0, log_std_decay_samples=128)
    for unit, low, high in (("task", -2.66, -2.6), ("run", -3.01, -2.99)):
        train(dataclasses.replace(two, iterations=4, eval_every=0, checkpoint_every=4, ppo=ppo, schedule_samples=unit),
              tmp_path / unit, progress=False)
        log_std = TrainedPolicy.load(tmp_path / unit / "checkpoints" / "iter_4.zip").model.policy.log_std.detach().numpy()
        assert low < log_std.min() and log_std.max() < high, unit


def test_exploration_decay_waits_for_stochastic_success(tmp_path):
    from myodex.rl.config import log_std_decay_start
    from myodex.rl.policy import TrainedPolicy

    ppo = PPOConfig(samples_per_iteration=64, batch_size=32, n_epochs=2, ent_coef=1.0,
                    final_log_std=-3.0, log_std_decay_samples=64, log_std_decay_success=0.5)
    evaluations = [(0, 0.2), (64, 0.6), (128, 0.9)]
    assert log_std_decay_start(ppo, evaluations) == 64
    assert log_std_decay_start(dataclasses.replace(ppo, log_std_decay_start=100), evaluations) == 128
    assert log_std_decay_start(ppo, evaluations[:1]) is None
    assert log_std_decay_start(dataclasses.replace(ppo, log_std_decay_success=None, log_std_decay_start=7)) == 7
    with pytest.raises(ValueError, match="needs final_log_std"):
        PPOConfig(log_std_decay_success=0.5)
    with pytest.raises(ValueError, match="--eval-every > 0"):
        _tiny(eval_every=0, ppo=ppo)
    # success 0 is reached at the first evaluation: the std is at its floor after 64 + 64 samples, so the third
    # rollout is capped there ...
    fired = dataclasses.replace(ppo, log_std_decay_success=0.0)
    one_task = dict(tasks="mouse-lift", iterations=3, eval_every=1, checkpoint_every=3)
    train(_tiny(ppo=fired, **one_task), tmp_path / "fired", progress=False)
    log_std = TrainedPolicy.load(tmp_path / "fired" / "checkpoints" / "iter_3.zip").model.policy.log_std
    assert log_std.detach().numpy().max() < -2.99
    # ... and an unreachable success keeps the cap at log_std_init (entropy pushes the std against it)
    never = dataclasses.replace(ppo, log_std_decay_success=1.5)
    train(_tiny(ppo=never, **one_task), tmp_path / "never", progress=False)
    log_std = TrainedPolicy.load(tmp_path / "never" / "checkpoints" / "iter_3.zip").model.policy.log_std
    assert -1.7 < log_std.detach().numpy().min() and log_std.detach().numpy().max() < -1.59


def test_exploration_decay_can_wait_for_the_noisy_policy_to_carry_the_object(tmp_path):
    from myodex.rl.config import log_std_decay_start
    from myodex.rl.policy import TrainedPolicy
    from myodex.rl.training import _stochastic_measures

    ppo = PPOConfig(samples_per_iteration=64, batch_size=32, n_epochs=2, ent_coef=1.0,
                    final_log_std=-3.0, log_std_decay_samples=64, log_std_decay_carry=0.5)
    config = _tiny(tasks="mouse-lift,duck-lift", ppo=ppo, schedule_samples="run")
    nan = float("nan")

    def row(samples, task, steps_off, mode="stochastic", success=0.1):
        return dict(samples=samples, task=task, mode=mode, steps_off_table=steps_off, success=success)

    # given counts of lifted reference frames; a task whose reference never lifts counts as carried
    lifted = {"mouse-lift": 40, "duck-lift": 36, "flat": 0}
    rows = [row(0, "mouse-lift", nan), row(0, "duck-lift", 30.0),  # an older row without lift metrics: not carried
            row(64, "mouse-lift", 10.0), row(64, "duck-lift", 99.0), row(64, "duck-lift", 99.0, mode="deterministic"),
            row(128, "mouse-lift", 20.0), row(128, "flat", 0.0)]
    measures = _stochastic_measures(rows, config, lifted)
    assert measures == [(0, pytest.approx(15 / 36)), (64, pytest.approx(0.625)), (128, pytest.approx(0.75))]
    assert log_std_decay_start(ppo, measures) == 64  # the first evaluation at or above 0.5
    by_success = dataclasses.replace(config, ppo=dataclasses.replace(ppo, log_std_decay_carry=None,
                                                                     log_std_decay_success=0.5))
    assert [m for _, m in _stochastic_measures(rows, by_success, lifted)] == pytest.approx([0.1, 0.1, 0.1])
    with pytest.raises(ValueError, match="not both"):
        dataclasses.replace(ppo, log_std_decay_success=0.5)
    with pytest.raises(ValueError, match=r"in \(0, 1\]"):
        dataclasses.replace(ppo, log_std_decay_carry=1.5)
    with pytest.raises(ValueError, match="log_std_decay_carry needs final_log_std"):
        PPOConfig(log_std_decay_carry=0.5)
    with pytest.raises(ValueError, match="log_std_decay_carry is checked .* --eval-every > 0"):
        _tiny(eval_every=0, ppo=ppo)
    # in training: the untrained policy does not carry the mouse, so the cap stays at log_std_init
    train(_tiny(ppo=ppo, tasks="mouse-lift", iterations=2, eval_every=1, checkpoint_every=2), tmp_path, progress=False)
    log_std = TrainedPolicy.load(tmp_path / "checkpoints" / "iter_2.zip").model.policy.log_std.detach().numpy()
    assert -1.7 < log_std.min() and log_std.max() < -1.59


def test_inference_normalisation_equals_what_training_fed_the_policy():
    from myodex.rl.training import make_training_env, observation_stats

    env = make_training_env(_tiny(num_envs=4))
    env.reset()
    rng = np.random.default_rng(0)
    for _ in range(5):
        normalised, *_ = env.step(rng.uniform(-1, 1, (4, env.action_space.shape[0])).astype(np.float32))
        raw = env.get_original_obs()
        np.testing.assert_allclose(observation_stats(env).normalize(raw), normalised, rtol=1e-5, atol=1e-5)
    assert np.abs(normalised).max() > 0.1 and not np.allclose(normalised, raw)  # statistics really applied


def test_typed_runs_resume_with_myodex_run_and_pin_the_prior(trained_run, tmp_path, monkeypatch, capsys):
    from myodex.cli import main
    from myodex.experiments.jobs import FinetuneJob, read_job, store_job

    monkeypatch.chdir(tmp_path)
    prior = tmp_path / "prior"
    import shutil

    shutil.copytree(trained_run, prior)
    tiny = ["--num-envs", "4", "--eval-episodes", "1", "--eval-every", "1", "--checkpoint-every", "1",
            "--ppo", "samples_per_iteration=64", "--ppo", "batch_size=32", "--no-progress"]
    assert main(["finetune", "--prior", "prior", "--task", "mouse-lift", "--iterations", "1",
                 "--run-dir", "runs/ft", *tiny]) == 0
    job = read_job("runs/ft")
    assert isinstance(job, FinetuneJob) and job.prior == "../prior" and job.iterations == 1  # relative to the run root
    pinned = json.loads((tmp_path / "runs/ft/config.json").read_text())["init_from"]
    assert pinned.endswith("prior/checkpoints/iter_2.zip")
    # the prior goes on; the fine-tuning resumed with a bigger budget keeps the checkpoint it began from
    (prior / "checkpoints" / "iter_3.zip").write_bytes((prior / "checkpoints" / "iter_2.zip").read_bytes())
    (prior / "checkpoints" / "latest.json").write_text(json.dumps({"iteration": 3, "file": "iter_3.zip"}))
    store_job("runs/ft", dataclasses.replace(job, iterations=2))
    monkeypatch.chdir(tmp_path / "runs")  # `myodex run` resolves the job's paths from its run root, not the cwd
    assert main(["run", "ft", "--no-progress"]) == 0
    assert "2 iterations" in capsys.readouterr().out
    assert json.loads((tmp_path / "runs/ft/config.json").read_text())["init_from"] == pinned
    # a fresh machine with the run's records and checkpoint but not its prior: the resume needs only its own
    shutil.rmtree(prior)
    store_job("ft", dataclasses.replace(job, iterations=3))
    assert main(["run", "ft", "--no-progress"]) == 0
    assert "3 iterations" in capsys.readouterr().out
    assert json.loads((tmp_path / "runs/ft/config.json").read_text())["init_from"] == pinned
    store_job("ft", dataclasses.replace(job, iterations=3, stop_at_success=0.8, stop_at_lifted_success=0.5))  # a rule
    with pytest.raises(ConfigMismatchError, match="seed: run has 0, now 7"):
        store_job("ft", dataclasses.replace(job, seed=7))
    assert main(["run", str(tmp_path)]) == 2  # not a run directory: a clear error
    assert "has no run.json" in capsys.readouterr().err


def test_network_updates_use_the_runs_physics_threads(tmp_path):
    """Concurrent runs with one physics thread each must not each start one torch thread per core."""
    import torch

    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        train(_tiny(iterations=1, eval_every=0, env=EnvConfig(num_threads=1)), tmp_path, progress=False)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


OFF_POLICY_TINY = ("buffer_size=2000", "learning_starts=64", "batch_size=32", "gradient_steps=1",
                   "policy_layers=32,32", "critic_layers=32,32")


@pytest.mark.parametrize("algorithm", ["sac", "tqc", "crossq"])
def test_off_policy_runs_resume_with_their_replay_buffer(tmp_path, algorithm):
    """Train, checkpoint with the buffer, resume exactly; evaluate through the one policy interface."""
    from myodex.overrides import apply_overrides
    from myodex.rl.config import OffPolicyConfig

    config = _tiny(iterations=3, eval_every=3, checkpoint_every=1, algorithm=algorithm,
                   off_policy=apply_overrides(OffPolicyConfig(), OFF_POLICY_TINY))
    train(dataclasses.replace(config, iterations=2), tmp_path, progress=False)
    buffers = sorted(p.name for p in tmp_path.glob("replay_buffer_iter_*"))
    assert buffers == ["replay_buffer_iter_2.pkl"]  # only the latest checkpoint's, no partial file left
    policy = TrainedPolicy.load(tmp_path)
    assert policy.header["config"]["algorithm"] == algorithm and policy.squash is np.tanh
    stored = policy.model.replay_buffer  # not in the checkpoint: loaded separately on resume
    assert stored is None or stored.size() == 0
    result = train(config, tmp_path, progress=False)
    assert result.iteration == 3 and (tmp_path / "replay_buffer_iter_3.pkl").is_file()
    rows = [r for r in result.final_metrics if r["mode"] == "stochastic"]
    assert len(rows) == 2 and all(0.0 <= r["success"] <= 1.0 for r in rows)
    actions = policy.act(np.zeros((3, policy.stats.mean.shape[0]), dtype=np.float32), False, np.random.default_rng(0))
    assert np.all(np.abs(actions) < 1.0)  # tanh-squashed samples stay strictly inside the box


@pytest.mark.parametrize("algorithm", ["sac", "crossq"])
def test_a_new_off_policy_actor_starts_at_action_0_like_ppo(algorithm):
    """The squashed actors' mean layer is zeroed at creation: without it their first mean actions sit up to 0.17
    away from action 0, the recipe's designed start. The zeroed layer still learns."""
    import torch

    from myodex.rl.algorithms import build_model
    from myodex.rl.training import make_training_env

    config = _tiny(algorithm=algorithm, off_policy=apply_overrides(OffPolicyConfig(), OFF_POLICY_TINY))
    env = make_training_env(config)
    model = build_model(env, config)
    observations = np.random.default_rng(0).standard_normal((5, env.observation_space.shape[0])).astype(np.float32)
    actions, _ = model.predict(observations, deterministic=True)
    assert np.array_equal(actions, np.zeros_like(actions))
    with torch.no_grad():
        features = model.actor.extract_features(torch.as_tensor(observations), model.actor.features_extractor)
        latent = model.actor.latent_pi(features)
    (model.actor.mu(latent) - 1).pow(2).sum().backward()  # a target off 0
    assert torch.count_nonzero(model.actor.mu.weight.grad) > 0  # moves the zeroed weights
    env.close()


def test_off_policy_resume_without_its_buffer_refills_before_updating(tmp_path, capsys):
    import torch

    from myodex.overrides import apply_overrides
    from myodex.rl.config import OffPolicyConfig
    from myodex.rl.training import _resume_or_build, _TrainingMonitor

    config = _tiny(iterations=1, eval_every=0, checkpoint_every=1, algorithm="sac",
                   off_policy=apply_overrides(OffPolicyConfig(), OFF_POLICY_TINY))
    train(config, tmp_path, progress=False)
    (tmp_path / "replay_buffer_iter_1.pkl").unlink()
    weights = {k: v.clone() for k, v in TrainedPolicy.load(tmp_path).model.policy.state_dict().items()}
    session = _resume_or_build(dataclasses.replace(config, iterations=2), RunDirectory(tmp_path))
    assert "refilling it with the current policy for 64 samples" in capsys.readouterr().err
    assert session.refill_until == 64 + 64
    monitor = _TrainingMonitor(None, config, session.refill_until)
    session.model.learn(total_timesteps=60, reset_num_timesteps=False, callback=monitor, progress_bar=False)
    after = session.model.policy.state_dict()
    assert all(torch.equal(weights[k], after[k]) for k in weights)  # no update while refilling
    assert session.model.replay_buffer.size() * 4 == 60 and session.model.gradient_steps == 0
    session.model.learn(total_timesteps=4, reset_num_timesteps=False, callback=monitor, progress_bar=False)
    after = session.model.policy.state_dict()
    assert session.model.gradient_steps == 1 and monitor.refill_until is None  # refilled: updates are back on
    assert not all(torch.equal(weights[k], after[k]) for k in weights)


def test_a_corrupt_replay_buffer_is_named_with_the_fix(tmp_path):
    from myodex.overrides import apply_overrides
    from myodex.rl.config import OffPolicyConfig

    config = _tiny(iterations=1, eval_every=0, checkpoint_every=1, algorithm="sac",
                   off_policy=apply_overrides(OffPolicyConfig(), OFF_POLICY_TINY))
    train(config, tmp_path, progress=False)
    buffer = tmp_path / "replay_buffer_iter_1.pkl"
    buffer.write_bytes(buffer.read_bytes()[:100])  # cut off, as by a full disk
    with pytest.raises(CheckpointError, match=r"replay_buffer_iter_1.pkl: unreadable replay buffer .* delete it"):
        train(dataclasses.replace(config, iterations=2), tmp_path, progress=False)
    buffer.unlink()  # the fix the message names: the run refills and goes on
    assert train(dataclasses.replace(config, iterations=2), tmp_path, progress=False).iteration == 2


def test_off_policy_rejects_ppo_only_options():
    from myodex.rl.recipes import get_recipe

    with pytest.raises(ValueError, match="exploration schedule .* is PPO's; sac"):
        _tiny(algorithm="sac", ppo=dataclasses.replace(TINY_PPO, final_log_std=-3.0))
    with pytest.raises(ValueError, match="algorithm must be one of"):
        _tiny(algorithm="ddpg")
    config = get_recipe("sac-shaped").train_config("duck-lift", samples=100_000, off_policy=("gradient_steps=4",))
    assert config.algorithm == "sac" and config.off_policy.gradient_steps == 4 and config.env.reference_init == 0.5


def test_sde_exploration_is_wired_into_ppo_and_its_checkpoints(tmp_path):
    """gSDE: log_std_init is the log std of the noise weights on the policy features, so the action std
    is about that times the feature norm (not exp(log_std_init)); the run resumes and evaluates like any."""
    from myodex.rl.recipes import get_recipe

    with pytest.raises(ValueError, match="exploration schedule is not available"):
        PPOConfig(use_sde=True, final_log_std=-3.0)
    with pytest.raises(ValueError, match="sde_sample_freq must be -1"):
        PPOConfig(use_sde=True, sde_sample_freq=0)
    with pytest.raises(ValueError, match="use_sde .* not for sac"):
        _tiny(algorithm="sac", ppo=dataclasses.replace(TINY_PPO, use_sde=True))
    ppo = dataclasses.replace(TINY_PPO, use_sde=True, sde_sample_freq=2, log_std_init=-3.5)
    train(_tiny(iterations=1, eval_every=1, checkpoint_every=1, ppo=ppo), tmp_path, progress=False)
    policy = TrainedPolicy.load(tmp_path / "checkpoints" / "iter_1.zip")
    assert policy.model.use_sde and policy.model.sde_sample_freq == 2
    assert tuple(policy.model.policy.log_std.shape) == (128, 45)  # per feature and action
    batch = TrackingBatch([get_task("mouse-lift")] * 2, EnvConfig(), seed=0)
    _, std = policy.distribution(batch.observe())
    assert 0.08 < std.mean() < 0.5, std.mean()  # exp(-3.5) = 0.03 if the weights were the action std
    train(_tiny(iterations=2, eval_every=1, checkpoint_every=1, ppo=ppo), tmp_path, progress=False)  # resumes
    assert sorted({r["iteration"] for r in RunDirectory(tmp_path).read_metrics()}) == [0, 1, 2]
    assert get_recipe("shaped-sde").ppo_config().use_sde


def test_shoulder_noise_starts_at_its_own_std_and_survives_resume_and_reset(tmp_path):
    """arm_log_std_init: the first NUM_ARM actions start at their own log std (per action, and per
    feature with gSDE), checkpoints keep what was learned, fine-tuning's reset restores both values."""
    import torch

    from myodex.rl.algorithms import build_model, reset_log_std
    from myodex.rl.recipes import get_recipe
    from myodex.rl.training import make_training_env

    with pytest.raises(ValueError, match="arm_log_std_init sets PPO's"):
        _tiny(algorithm="sac", ppo=dataclasses.replace(TINY_PPO, arm_log_std_init=-3.0))
    ppo = dataclasses.replace(TINY_PPO, arm_log_std_init=-3.0)
    train(_tiny(iterations=1, eval_every=1, checkpoint_every=1, ppo=ppo), tmp_path, progress=False)
    log_std = TrainedPolicy.load(tmp_path / "checkpoints" / "iter_1.zip").model.policy.log_std.detach().numpy()
    assert np.allclose(log_std[:6], -3.0, atol=0.01) and np.allclose(log_std[6:], -1.6, atol=0.01), log_std
    sde = _tiny(ppo=dataclasses.replace(ppo, use_sde=True))
    model = build_model(make_training_env(sde), sde)
    assert (model.policy.log_std[:, :6] == -3.0).all() and (model.policy.log_std[:, 6:] == -1.6).all()
    with torch.no_grad():
        model.policy.log_std.fill_(0.0)
    reset_log_std(model, sde.ppo)
    assert (model.policy.log_std[:, :6] == -3.0).all() and (model.policy.log_std[:, 6:] == -1.6).all()
    reach = get_recipe("shaped-reach")
    assert reach.env_config().arm_action_scale == 1.0 and reach.ppo_config().arm_log_std_init == -3.0
    grasp = get_recipe("shaped-grasp")
    assert grasp.env_config() == dataclasses.replace(reach.env_config(), reward=dataclasses.replace(
        reach.env_config().reward, coarse_hand_pose_scale=1.0)) and grasp.ppo_config() == reach.ppo_config()
    grasp_init = get_recipe("shaped-grasp-init")
    assert grasp_init.env_config() == dataclasses.replace(reach.env_config(), grasp_init=0.25)
    long = get_recipe("shaped-long")
    assert long.env_config() == dataclasses.replace(reach.env_config(), training_fail_distance=2.0)
    assert long.env_config().for_evaluation().training_fail_distance is None
    grip = get_recipe("shaped-grip")
    assert grip.env_config() == dataclasses.replace(reach.env_config(), reward=dataclasses.replace(
        reach.env_config().reward, grip_scale=1.0)) and grip.ppo_config() == reach.ppo_config()
    held = get_recipe("shaped-held")
    assert held.env_config() == dataclasses.replace(reach.env_config(), held_init=0.25)
    every = get_recipe("shaped-grasp-all")
    assert every.env_config() == dataclasses.replace(
        reach.env_config(), reference_init=0.25, grasp_init=0.25, grasp_target="synthesised", held_init=0.25,
        training_fail_distance=2.0,
        reward=dataclasses.replace(reach.env_config().reward, grip_scale=1.0, lift_off_table=True))
    assert every.ppo_config() == reach.ppo_config()
    adroit = get_recipe("adroit-shaped").env_config()
    assert adroit.robot == "adroit" and adroit.reward.grip_scale == 1.0 and adroit.held_init == 0.25
    frontier = get_recipe("shaped-grasp-frontier").env_config()
    assert get_recipe("shaped-grasp-pose").env_config() == dataclasses.replace(
        frontier, reward=dataclasses.replace(frontier.reward, grasp_pose_scale=1.0))
    pose = get_recipe("shaped-grasp-pose").env_config()
    assert get_recipe("shaped-grasp-arm").env_config() == dataclasses.replace(pose, arm_action="grasp", reference_init=0.0,
                                                                               grasp_synthesis="v2")
    adroit_grasp = get_recipe("adroit-grasp").env_config()
    assert adroit_grasp == dataclasses.replace(
        adroit, grasp_init=0.25, grasp_target="synthesised", grasp_synthesis="v2", grasp_levels=10,
        grasp_schedule="frontier", reward=dataclasses.replace(adroit.reward, grasp_pose_scale=1.0, lift_off_table=True))
    assert get_recipe("adroit-grasp-arm").env_config() == dataclasses.replace(
        adroit_grasp, arm_action="grasp", physics=dataclasses.replace(adroit_grasp.physics, adroit_arm="stiff"))


def test_training_episodes_log_their_reward_terms_per_task():
    from myodex.env.vec_env import MyoDexVecEnv
    from myodex.rl.training import _TrainingMonitor

    env = EnvConfig(hand_fail_distance=1e-3)  # the wrist is farther from the object: every episode ends at once
    vec = MyoDexVecEnv([get_task("mouse-lift")] * 2, env)
    vec.reset()
    _, _, done, infos = vec.step(np.zeros((2, vec.action_space.shape[0]), dtype=np.float32))
    assert done.all()
    recorded = {}

    class Recorder:
        def record(self, key, value):
            recorded[key] = value

    monitor = _TrainingMonitor(None, _tiny(env=env))
    monitor.model, monitor.locals = types.SimpleNamespace(logger=Recorder()), {"infos": infos}
    monitor._on_step()
    monitor._on_rollout_end()
    terms = {key.rsplit("/", 1)[-1] for key in recorded if "/reward/" in key}
    assert terms == set(env.reward.scales())  # every term, so a run shows where its return came from
    assert recorded["train_task/mouse-lift/reward/tracking"] == pytest.approx(infos[0]["episode_metrics"]["reward/tracking"])
    assert recorded["train_task/mouse-lift/episode_length"] == 1.0
    assert not any(key.startswith("train_start/") for key in recorded)  # one start kind: no breakdown
    mixed = dataclasses.replace(env, reference_init=0.5)  # training episodes from two kinds of start
    vec = MyoDexVecEnv([get_task("mouse-lift")] * 8, mixed, seed=0)
    vec.reset()
    _, _, _, infos = vec.step(np.zeros((8, vec.action_space.shape[0]), dtype=np.float32))
    episodes = [info["episode_metrics"] for info in infos]
    assert {m["start"] for m in episodes} == {"pregrasp", "reference"}
    recorded.clear()
    monitor.locals = {"infos": infos}
    monitor._on_step()
    monitor._on_rollout_end()
    for start in ("pregrasp", "reference"):
        these = [m for m in episodes if m["start"] == start]
        assert recorded[f"train_start/mouse-lift/{start}/episodes"] == len(these)
        assert recorded[f"train_start/mouse-lift/{start}/max_lift"] == pytest.approx(np.mean([m["max_lift"] for m in these]))


def test_lift_curriculum_raises_the_object_weight_and_evaluation_uses_the_real_one(tmp_path):
    from myodex.rl.training import _TrainingMonitor, make_training_env
    from myodex.rl.algorithms import build_model

    env = dataclasses.replace(EnvConfig(), object_weight=0.2, object_weight_samples=128)
    config = _tiny(iterations=2, eval_every=2, checkpoint_every=2, env=env)
    training_env = make_training_env(config)
    model, monitor = build_model(training_env, config), _TrainingMonitor(None, config)
    batch = training_env.venv.batch

    def weights():
        return {round(1.0 - m.body_gravcomp[m.body(t.object).id], 6) for m, t in zip(batch.backend.models, batch.env_tasks)}

    assert weights() == {0.2}
    model.learn(total_timesteps=64, callback=monitor, progress_bar=False)
    model.learn(total_timesteps=64, reset_num_timesteps=False, callback=monitor, progress_bar=False)
    assert weights() == {0.4}  # the second rollout started at 64 samples of the run, 32 of each task's 128: 0.2 + 0.8 / 4
    train(config, tmp_path, progress=False)
    policy = TrainedPolicy.load(tmp_path)
    tasks = resolve_tasks(TASKS)
    real = evaluate(policy, tasks, episodes=1, modes=("deterministic",), env_config=EnvConfig())
    assert evaluate(policy, tasks, episodes=1, modes=("deterministic",)) == real


def test_a_run_stored_by_an_older_myodex_resumes(trained_run, tmp_path):
    """Fields added to the job and config types since a run started (robot, algorithm, off_policy ...)
    take their defaults: the stored run.json and config.json still describe the same job."""
    import shutil

    from myodex.experiments.jobs import TrainJob, read_job, store_job

    run = tmp_path / "old"
    shutil.copytree(trained_run, run)
    store_job(run, TrainJob(_tiny()))
    stored = json.loads((run / "run.json").read_text())
    for key in ("algorithm", "off_policy"):
        del stored["job"]["config"][key]
    del stored["job"]["config"]["env"]["robot"]
    (run / "run.json").write_text(json.dumps(stored))
    config = json.loads((run / "config.json").read_text())
    del config["algorithm"], config["off_policy"]
    (run / "config.json").write_text(json.dumps(config))
    job = read_job(run)
    store_job(run, dataclasses.replace(job, config=dataclasses.replace(job.config, iterations=3)))  # no mismatch
    result = train(read_job(run).config, run, progress=False)
    assert result.iteration == 3
    with pytest.raises(ConfigMismatchError, match="seed: run has 0, now 4"):
        store_job(run, TrainJob(_tiny(seed=4)))


def test_a_new_policy_starts_as_a_clone_of_its_plans(tmp_path, monkeypatch):
    """demonstrations: the policy's mean is fitted to a plan's actions at its replay's states, the clone's
    actor waits for the critic, and a plan made for another task or other settings is refused by name;
    plan_demonstrations plans each task into RUN/plans first (once: a rerun reuses them)."""
    import torch

    from myodex.rl import planning, training

    task = get_task("mouse-lift")
    env = EnvConfig(muscle_action="hold")
    plan = planning.plan_task(task, env, planning.PlanConfig(population=2, elites=1, iterations=1))
    plan.save(tmp_path / "mouse.npz")
    for name, value in (("BC_STEPS", 200), ("BC_REPLAYS", 2), ("BC_ROUNDS", 2)):  # a small fit, fast
        monkeypatch.setattr(training, name, value)
    config = _tiny(tasks="mouse-lift", env=env, demonstrations=("mouse.npz",))
    run = RunDirectory(tmp_path / "run")
    session = training._resume_or_build(config, run)
    observations, actions = planning.replay_plan(plan, env)
    assert len(actions) >= 10 and np.array_equal(actions, plan.actions[:len(actions)])
    older = dataclasses.replace(plan, env={k: v for k, v in plan.env.items() if k != "arm_feedforward"})
    assert np.array_equal(planning.replay_plan(older, env)[1], actions)  # a plan from before a setting: made without it
    policy = session.model.policy
    with torch.no_grad():
        cloned = policy.get_distribution(torch.as_tensor(session.env.normalize_obs(observations))).distribution.mean
    error, unfitted = float(torch.mean((cloned - torch.as_tensor(actions)) ** 2)), float(np.mean(actions ** 2))
    assert error < 0.01 * unfitted  # fitted (measured 7e-7 against 0.026): an untrained policy's mean is ~0
    monitor = training._TrainingMonitor(None, config)
    monitor.init_callback(session.model)
    monitor.on_rollout_start()
    assert not any(p.requires_grad for p in training._actor_parameters(policy))  # the critic learns first
    session.model.num_timesteps = training.BC_CRITIC_ITERATIONS * config.samples_per_iteration
    monitor.on_rollout_start()
    assert all(p.requires_grad for p in training._actor_parameters(policy))
    session.env.close()
    with pytest.raises(ValueError, match="mouse.npz: a plan for mouse-lift, which this run does not train"):
        training._resume_or_build(_tiny(tasks="cylindersmall-lift", env=env, demonstrations=("mouse.npz",)),
                                  RunDirectory(tmp_path / "other"))
    with pytest.raises(ValueError, match=r"other environment settings \(env.muscle_action\)"):
        planning.replay_plan(plan, EnvConfig())
    with pytest.raises(ValueError, match="warm-start a new PPO policy"):
        _tiny(demonstrations=("mouse.npz",), algorithm="sac")
    made = []
    monkeypatch.setattr(planning, "plan_task", lambda task, env: made.append(task.name) or plan)
    monkeypatch.setattr(training, "BC_STEPS", 1)
    for _ in range(2):
        training._resume_or_build(_tiny(tasks="mouse-lift", env=env, plan_demonstrations=True),
                                  RunDirectory(tmp_path / "planned")).env.close()
    assert made == ["mouse-lift"] and (tmp_path / "planned" / "plans" / "mouse-lift.npz").is_file()


def test_the_imitation_term_pulls_the_policy_back_to_its_plans(tmp_path, monkeypatch):
    """ppo.imitation_rate (DAPG's decaying term): after each PPO update of a cloned policy whose actor learns, the
    mean takes steps back toward the plans' actions; the rate decays per iteration; the term needs plans."""
    import torch

    from myodex.rl import planning, training

    env = EnvConfig(muscle_action="hold")
    plan = planning.plan_task(get_task("mouse-lift"), env, planning.PlanConfig(population=2, elites=1, iterations=1))
    plan.save(tmp_path / "mouse.npz")
    for name, value in (("BC_STEPS", 200), ("BC_REPLAYS", 2), ("BC_ROUNDS", 1)):
        monkeypatch.setattr(training, name, value)
    ppo = dataclasses.replace(TINY_PPO, imitation_rate=1e-2, imitation_decay=0.9)
    config = _tiny(tasks="mouse-lift", env=env, demonstrations=("mouse.npz",), ppo=ppo)
    session = training._resume_or_build(config, RunDirectory(tmp_path / "run"))
    observations, actions = session.demonstrations
    policy = session.model.policy

    def error() -> float:
        with torch.no_grad():
            mean = policy.get_distribution(torch.as_tensor(session.env.normalize_obs(observations))).distribution.mean
        return float(torch.mean((mean - torch.as_tensor(actions)) ** 2))

    cloned = error()
    with torch.no_grad():  # what a PPO update that walks away from the plans does
        policy.action_net.bias.add_(0.3)
    walked = error()
    assert walked > 10 * cloned
    monitor = training._TrainingMonitor(None, config)
    monitor.demonstrations = session.demonstrations
    monitor.init_callback(session.model)
    session.model.num_timesteps = training.BC_CRITIC_ITERATIONS * config.samples_per_iteration  # the actor learns
    monitor.on_rollout_start()  # rate 1e-2 * 0.9 ** 5: 20 Adam steps of ~6e-3 each, against the bias's 0.3
    pulled = error()
    assert pulled < 0.7 * walked
    session.model.num_timesteps = 400 * config.samples_per_iteration  # rate 1e-2 * 0.9 ** 400: no move left
    monitor.on_rollout_start()
    assert error() == pytest.approx(pulled, rel=1e-6)
    session.env.close()
    with pytest.raises(ValueError, match="imitation_rate pulls the policy toward demonstrations"):
        _tiny(ppo=ppo)
    with pytest.raises(ValueError, match="imitation_decay in"):
        PPOConfig(imitation_decay=0.0)


def test_action_plan_makes_action_zero_play_the_plan_and_the_policy_a_residual_on_it(tmp_path, monkeypatch):
    from myodex.env.plans import Plan
    from myodex.rl.planning import check_action_plans
    from myodex.rl.recipes import get_recipe

    task, env = get_task("duck-lift"), get_recipe("start").env_config().for_evaluation()
    rng = np.random.default_rng(0)
    actions = np.clip(0.3 * rng.standard_normal((20, 45)), -1, 1)  # shorter than the episode: its last one is held
    plan = Plan(task.name, actions.astype(np.float32), 0.0, 0.0, 0.0, 0.0, 1, 0.0, dataclasses.asdict(env))
    plan.save(tmp_path / "plans" / "duck.npz")
    monkeypatch.chdir(tmp_path)  # relative paths are read from the working directory
    planned = TrackingBatch([task] * 2, dataclasses.replace(env, action_plan="plans"))  # a directory of plans
    direct = TrackingBatch([task] * 2, env)
    residual = np.zeros((2, 45))
    residual[1, 10:] = 0.2  # env 1 adds a residual to the plan
    for step in range(30):
        played = plan.actions[min(step, len(actions) - 1)].astype(float)  # as stored: float32
        planned.step(residual)
        direct.step(np.stack([played, np.clip(played + residual[1], -1, 1)]))
        np.testing.assert_allclose(planned.backend.qpos, direct.backend.qpos, rtol=0, atol=1e-12)
    assert np.abs(planned.backend.qpos[0] - planned.backend.qpos[1]).max() > 1e-3  # the residual acted

    check_action_plans(dataclasses.replace(env, action_plan="plans/duck.npz"))  # made under these settings
    with pytest.raises(ValueError, match=r"other environment settings \(env.reward.effort_scale\)"):
        check_action_plans(dataclasses.replace(env, action_plan="plans/duck.npz",
                                               reward=dataclasses.replace(env.reward, effort_scale=0.5)))
    with pytest.raises(ValueError, match="has no plan for mouse-lift .*myodex plan mouse-lift"):
        TrackingBatch([get_task("mouse-lift")], dataclasses.replace(env, action_plan="plans"))
    with pytest.raises(ValueError, match="no such file or directory"):
        TrackingBatch([task], dataclasses.replace(env, action_plan="nowhere.npz"))

    # a new policy on the plan starts with its mean exactly 0, so its first evaluation is the plan's episode
    replay = TrackingBatch([task], dataclasses.replace(env, action_plan="plans"))
    for _ in range(task.horizon):
        if (replay.step(np.zeros((1, 45))).terminated[0]):
            break
    training_env = dataclasses.replace(get_recipe("start").env_config(), action_plan="plans")
    train(_tiny(iterations=1, tasks=task.name, env=training_env), tmp_path / "run", progress=False)
    first = [r for r in RunDirectory(tmp_path / "run").read_metrics() if r["iteration"] == 0 and r["mode"] == "deterministic"]
    played = replay.episode_metrics(0)
    assert (first[0]["success"], first[0]["episode_length"]) == (pytest.approx(played["success"]), played["episode_length"])
    assert first[0]["return"] == pytest.approx(played["return"], rel=1e-9)  # a mean off 0 by 0.01 changes it
    with pytest.raises(ValueError, match="other environment settings"):
        train(_tiny(iterations=1, tasks=task.name, env=dataclasses.replace(training_env, substeps=5)), tmp_path / "other",
              progress=False)
