import json
import os
import re
import socket

import pytest

from myodex.experiments.report import iterations_to_solve, write_report
from myodex.experiments.runner import plan_status, run_plan, run_progress, run_status
from myodex.experiments.specs import SPECS, Plan, Run, plan_experiment
from myodex.tasks import UnknownTaskError
from pngcheck import LINE_COLOURS, blended_pixels, read_png


@pytest.mark.parametrize("name", sorted(SPECS))
def test_every_spec_is_a_valid_run_graph(name):
    plan = plan_experiment(name)
    names = [r.name for r in plan.runs]
    assert len(names) == len(set(names))
    position = {n: i for i, n in enumerate(names)}
    for run in plan.runs:
        assert all(position[d] < position[run.name] for d in run.deps), f"{run.name} listed before a dependency"
    referenced = {r for c in plan.comparisons for runs in c.learners.values() for r in runs.values()}
    referenced |= {e.run for e in plan.evaluations}
    assert referenced <= set(names)


def test_transfer_spec_shape_and_scaling():
    plan = plan_experiment("transfer", scale=0.02)
    assert len(plan.tasks) == 43 and plan.budget["finetune_iterations"] == 250
    learners = plan.comparisons[0].learners
    assert set(learners) == {"expert", "student", "myodex"} and all(len(v) == 43 for v in learners.values())
    student = next(r for r in plan.runs if r.name == "student-myodex14")
    assert len(student.deps) == 14 and student.job.config.samples_per_expert == 20000  # 1M per expert x 0.02
    assert student.job.config.experts == student.deps
    finetune = next(r for r in plan.runs if r.name == "ft-myodex-" + plan.tasks[0])
    assert finetune.deps == ("prior-myodex14",) and finetune.job.iterations == 250
    assert finetune.job.prior == "prior-myodex14" and finetune.job.task == plan.tasks[0]
    subset = plan_experiment("transfer", scale=0.02, tasks="mouse-lift,duck-lift")
    assert subset.tasks == ["mouse-lift", "duck-lift"] and len(subset.runs) == 14 + 1 + 1 + 3 * 2


def test_checkpoint_spec_finetunes_from_each_kept_checkpoint():
    plan = plan_experiment("checkpoints", scale=0.01, tasks="mouse-lift")
    prior = next(r for r in plan.runs if r.name == "prior-myodex14-long")
    assert prior.job.config.checkpoint_at == (25, 75, 125, 375) and prior.job.config.iterations == 375
    sources = sorted(r.job.prior for r in plan.runs if r.job.kind == "finetune")
    assert sources == [f"prior-myodex14-long/checkpoints/iter_{i}.zip" for i in (125, 25, 375, 75)]


def test_a_spec_trains_with_the_recipe_its_root_was_started_with(tmp_path, capsys):
    """--recipe sets every train run's recipe; the root's manifest keeps it, so a later command without
    --recipe plans the same runs (a root from before the option was planned with 'paper')."""
    from myodex.cli import main
    from myodex.experiments.runner import read_plan, write_manifest
    from myodex.rl.recipes import DEFAULT_RECIPE

    plan = plan_experiment("transfer", scale=0.01, tasks="mouse-lift", recipe="shaped")
    trained = [r.job.config for r in plan.runs if r.job.kind == "train"]
    assert trained and {c.recipe for c in trained} == {"shaped"} and all(c.env.reference_init == 0.5 for c in trained)
    assert plan_experiment("transfer", scale=0.01, tasks="mouse-lift").recipe == DEFAULT_RECIPE
    root = tmp_path / "transfer"
    write_manifest(root, plan)
    assert read_plan(root).recipe == "shaped"
    assert main(["experiment", "status", "transfer", "--run-root", str(root)]) == 0
    assert "recipe shaped," in capsys.readouterr().out
    with pytest.raises(ValueError, match="unknown recipe 'shapd'.*myodex recipes"):
        plan_experiment("transfer", recipe="shapd")


def test_an_existing_prior_and_teachers_replace_the_runs_that_would_train_them():
    """--prior / --teachers: no prior and no myodex14 experts are trained; the fine-tunings start from the
    given prior (no dependency), the student is distilled from the teachers; every expert and fine-tuning
    gets the env overrides and the stop rule, every fine-tuning the plan's recipe and the action-mean reset."""
    from myodex.experiments.specs import PlanOptions

    options = PlanOptions(prior="myodex14", teachers=("../a", "../b"), env=("substeps=5",), stop_at_success=0.8,
                          stop_at_lifted_success=0.5, reset_action_mean=True)
    plan = plan_experiment("transfer", scale=0.02, tasks="mouse-lift,cup-pass1", options=options)
    names = [r.name for r in plan.runs]
    assert names == ["student-myodex14", "ft-myodex-mouse-lift", "expert-mouse-lift", "ft-student-mouse-lift",
                     "ft-myodex-cup-pass1", "expert-cup-pass1", "ft-student-cup-pass1"]  # task by task
    runs = {r.name: r for r in plan.runs}
    assert runs["student-myodex14"].deps == () and runs["student-myodex14"].job.config.experts == ("../a", "../b")
    myodex, student = runs["ft-myodex-cup-pass1"], runs["ft-student-cup-pass1"]
    assert myodex.deps == () and myodex.job.prior == "myodex14" and student.deps == ("student-myodex14",)
    for job in (myodex.job, student.job):
        assert job.recipe == plan.recipe and job.env == ("substeps=5",) and job.reset_action_mean
        assert (job.stop_at_success, job.stop_at_lifted_success) == (0.8, 0.5)
    expert = runs["expert-cup-pass1"].job.config
    assert expert.env.substeps == 5 and (expert.stop_at_success, expert.stop_at_lifted_success) == (0.8, 0.5)
    assert list(plan.comparisons[0].learners) == ["expert", "student", "myodex"]  # the report's column order
    zero = plan_experiment("zero-shot", tasks="mouse-lift", options=PlanOptions(prior="myodex14"))
    assert [(r.name, r.deps, r.job.checkpoint) for r in zero.runs] == [("eval-prior-myodex14-zero-shot", (), "myodex14")]
    with pytest.raises(ValueError, match="no myodex14 prior to replace.*--prior applies to transfer"):
        plan_experiment("checkpoints", tasks="mouse-lift", options=PlanOptions(prior="myodex14"))
    with pytest.raises(ValueError, match="no myodex14 teachers to replace.*--teachers applies to transfer, multitask"):
        plan_experiment("zero-shot", tasks="mouse-lift", options=PlanOptions(teachers=("../a",)))


def test_the_adroitdex_comparison_leaves_out_the_student_and_sets_the_paper_adroit_numbers_beside_it():
    """--no-student plans neither the student nor the 14 experts it is distilled from (the paper compares AdroitDex
    with PGDM's experts only); a recipe on the Adroit makes the plan an Adroit one, with the paper's AdroitDex numbers;
    teachers for a student that is left out are refused."""
    from myodex.experiments.specs import PAPER_ADROITDEX, PlanOptions

    options = PlanOptions(prior="../prior", student=False)
    plan = plan_experiment("transfer", scale=0.01, tasks="mouse-lift,duck-lift", recipe="adroit-grip", options=options)
    assert [r.name for r in plan.runs] == ["ft-myodex-mouse-lift", "expert-mouse-lift", "ft-myodex-duck-lift",
                                           "expert-duck-lift"]
    assert plan.robot == "adroit" and plan.prior_name == "AdroitDex"
    assert plan.runs[1].job.config.env.robot == "adroit"
    assert list(plan.comparisons[0].learners) == ["expert", "myodex"] and plan.comparisons[0].paper == PAPER_ADROITDEX
    assert "no distilled student (--no-student)" in options.describe()
    assert plan.title == "1. Transfer on unseen tasks: experts from scratch vs fine-tuned AdroitDex (on the Adroit)"
    assert plan_experiment("transfer", tasks="mouse-lift").title == (
        "1. Transfer on unseen tasks: experts from scratch vs fine-tuned student vs fine-tuned MyoDex")
    multitask = plan_experiment("multitask", tasks="mouse-lift", options=PlanOptions(prior="../prior", student=False))
    assert [r.name for r in multitask.runs] == ["eval-prior-myodex14-multi-task"] and multitask.robot == "myohand"
    assert multitask.title == "2. Multi-task comparison on myodex14: MyoDex"
    with pytest.raises(ValueError, match="--teachers are the experts of the distilled student, which --no-student"):
        plan_experiment("transfer", tasks="mouse-lift", options=PlanOptions(teachers=("../a",), student=False))
    # without a recipe, --robot adroit (= --env robot=adroit) plans with the Adroit's default recipe
    from myodex.cli import _experiment_plan, build_parser
    from myodex.rl.recipes import DEFAULT_RECIPES

    command = ["experiment", "status", "transfer", "--tasks", "mouse-lift", "--robot", "adroit", "--no-student",
               "--run-root", "/nonexistent/root"]
    adroit = _experiment_plan(build_parser().parse_args(command))[1]
    assert adroit.recipe == DEFAULT_RECIPES["adroit"] != DEFAULT_RECIPES["myohand"] and adroit.robot == "adroit"
    # a prior of the other robot is refused before anything runs
    with pytest.raises(ValueError, match="--prior myodex14 is a myohand policy, but this plan's runs are on the adroit"):
        _experiment_plan(build_parser().parse_args(command + ["--prior", "myodex14"]))


def test_a_root_remembers_its_options(tmp_path, capsys):
    """The options are stored in experiment.json and planned again by a command that gives none; a given
    one replaces the stored one; a prior that does not exist is named."""
    import dataclasses

    from myodex.cli import _experiment_plan, build_parser, main
    from myodex.experiments.runner import read_plan, write_manifest
    from myodex.experiments.specs import PlanOptions

    root = tmp_path / "transfer"
    plan = plan_experiment("transfer", scale=0.01, tasks="mouse-lift",
                           options=PlanOptions(prior="myodex14", env=("substeps=5",), stop_at_success=0.8))
    write_manifest(root, plan)
    assert read_plan(root).options == plan.options
    assert main(["experiment", "status", "transfer", "--run-root", str(root), "--json"]) == 0
    states = json.loads(capsys.readouterr().out)
    assert "prior-myodex14" not in states and "ft-myodex-mouse-lift" in states
    args = build_parser().parse_args(["experiment", "status", "transfer", "--run-root", str(root), "--stop-at-success", "0.9"])
    assert _experiment_plan(args)[1].options == dataclasses.replace(plan.options, stop_at_success=0.9)
    args = build_parser().parse_args(["experiment", "status", "transfer", "--run-root", str(root), "--no-student"])
    assert _experiment_plan(args)[1].options == dataclasses.replace(plan.options, student=False)
    assert main(["experiment", "status", "transfer", "--run-root", str(root), "--prior", str(tmp_path / "nope.zip")]) == 2
    assert "--prior " + str(tmp_path / "nope.zip") + ": no such checkpoint" in capsys.readouterr().err


def test_unknown_spec_suggests_names():
    with pytest.raises(UnknownTaskError, match="transfer"):
        plan_experiment("transfr")


def test_iterations_to_solve_is_the_first_evaluation_at_0_8():
    rows = [{"iteration": i, "mode": m, "success": s} for i, m, s in
            [(0, "deterministic", 0.1), (5, "stochastic", 0.9), (10, "deterministic", 0.79), (15, "deterministic", 0.8),
             (20, "deterministic", 0.95)]]
    assert iterations_to_solve(rows) == 15
    assert iterations_to_solve(rows[:3]) is None


def test_the_report_summarises_finished_runs_and_holds_a_stopped_run_s_last_success(tmp_path):
    """A run stopped at its stop rule is done: it counts as solved at the evaluation that solved it, and its
    curve holds that success; a run still going shows in the per-task table, not in the summary."""
    from myodex.experiments.report import _value_at
    from myodex.experiments.runner import write_manifest
    from myodex.rl.run_dir import RunDirectory

    def rows(task, successes):
        return [{"iteration": 10 * k, "samples": 40960 * k, "task": task, "mode": "deterministic", "success": value,
                 "object_error": 0.01, "orientation_error": 0.1, "solved": value >= 0.8, "return": 0.0,
                 "episode_length": 100, "episodes": 1, "wall_time_s": float(k)} for k, value in enumerate(successes)]

    curves = {"stopped": rows("mouse-lift", [0.2, 0.5, 0.9]), "running": rows("duck-lift", [0.1, 0.3, 0.4, 0.6, 0.7])}
    for name, curve in curves.items():
        (tmp_path / name).mkdir()
        RunDirectory(tmp_path / name).append_metrics(curve)
        (tmp_path / name / "status.json").write_text(json.dumps({"state": "done" if name == "stopped" else "running",
                                                                 "host": socket.gethostname(), "pid": os.getpid()}))
    plan = Plan("transfer", 0.01, ["mouse-lift", "duck-lift"], runs=[Run(n, _tiny_train_job()) for n in curves],
                budget={"pretrain_iterations": 125, "finetune_iterations": 125, "samples_per_expert": 10000,
                        "samples_per_iteration": 4096})
    from myodex.experiments.specs import Comparison

    plan.comparisons.append(Comparison("transfer", {"myodex": {"mouse-lift": "stopped", "duck-lift": "running"}}))
    write_manifest(tmp_path, plan)
    text = write_report(tmp_path, tmp_path / "report").read_text()
    assert "| myodex | 1/1 (100%) | 0.90 ± 0.00 | 20 ± 0 | 0.08 ± 0.00 |" in text  # iteration 20 = 81,920 samples
    assert "| mouse-lift | 0.50 | 0.90 | 0.90 | 20 |" in text and "| duck-lift | 0.30 | 0.40 | 0.60 | — |" in text  # S@10/20/30
    assert _value_at(curves["stopped"], 40, "success", finished=True) == 0.9  # held past its stop
    assert _value_at(curves["running"], 50, "success", finished=False) is None  # not there yet
    assert _value_at(curves["running"], 5, "success", finished=False) == 0.1


def _check_smoke(root, tmp_path):
    plan = plan_experiment("smoke")
    assert set(plan_status(root, plan).values()) == {"done"}
    report = write_report(root, tmp_path / "report")
    text = report.read_text()
    for section in ("## transfer", "## zero-shot", "## robustness", "| expert |", "| student |", "| myodex |", "0.89 ± 0.25"):
        assert section in text
    # figure 1: a curve per learner, one line colour each (its legend entry alone is ~70 pixels; equal
    # values hide one learner's line under another's, as the smoke runs' success curves do)
    curves = read_png(tmp_path / "report" / "fig1_transfer_curves.png", (1210, 440))  # 11 x 4 in at 110 dpi
    for colour, learner in zip(LINE_COLOURS, ("expert", "student", "myodex")):
        assert blended_pixels(curves, colour).sum() > 400, learner
    noise = read_png(tmp_path / "report" / "success_vs_noise.png", (550, 385))  # 5 x 3.5 in at 110 dpi
    assert blended_pixels(noise, LINE_COLOURS[0]).sum() > 150  # mean success over the noise levels
    student = json.loads((root / "student-cylindersmall-lift+phone-lift" / "config.json").read_text())
    assert student["distill"]["samples_per_expert"] == 1000


def test_smoke_pipeline_on_ray_then_rerun_on_the_local_pool_is_idempotent(tmp_path):
    """The whole pipeline through the ray executor (where runs execute, and each dependent waiting for its inputs:
    the fine-tunings for their prior and student, the evaluations for their checkpoints); then the local pool
    (the default executor, also under test_a_failed_run_blocks_its_dependents_only) finds every run done."""
    pytest.importorskip("ray")
    import ray

    root = tmp_path / "smoke"
    messages = []
    try:
        states = run_plan(plan_experiment("smoke"), root, workers=2, ray_address="local", log=messages.append)
    finally:
        ray.shutdown()
    assert set(states.values()) == {"done"}, "\n".join(messages)
    _check_smoke(root, tmp_path)
    again = []
    run_plan(plan_experiment("smoke"), root, workers=2, log=again.append)
    assert again == ["smoke at scale 1: 11 runs, 11 already done, 2 worker(s)"]
    # a synergy analysis written under the run root becomes a report section
    from myodex.analysis.synergy import analyse, write_outputs
    from myodex.rl import TrainedPolicy
    from myodex.tasks import resolve_tasks

    prior = TrainedPolicy.load(root / "prior-cylindersmall-lift+phone-lift")
    write_outputs(analyse([("prior", prior, resolve_tasks("cylindersmall-lift,phone-lift"))], rollouts=1,
                          max_synergies=3, similarity_synergies=2, seeds=1), root / "synergy")
    text = write_report(root, tmp_path / "report2").read_text()
    assert "## muscle synergies (synergy)" in text and "![vaf](synergy0_vaf.png)" in text
    # the report shows the analysis' own figure
    assert (tmp_path / "report2" / "synergy0_vaf.png").read_bytes() == (root / "synergy" / "vaf.png").read_bytes()


def _tiny_train_job(task="mouse-lift"):
    from myodex.experiments.jobs import TrainJob
    from myodex.rl.recipes import get_recipe

    return TrainJob(get_recipe("paper").train_config(task, iterations=1, ppo=("samples_per_iteration=64", "batch_size=32"),
                                                     num_envs=4, eval_episodes=1, eval_every=0))


def test_a_failed_run_blocks_its_dependents_only(tmp_path):
    from myodex.experiments.jobs import EvalJob

    plan = Plan("custom", 1.0, ["mouse-lift"], runs=[
        Run("broken", EvalJob("missing.zip", out="broken/eval.json")),
        Run("after-broken", EvalJob("broken"), ("broken",)),
        Run("independent", _tiny_train_job()),
    ])
    messages = []
    states = run_plan(plan, tmp_path, workers=2, log=messages.append)
    assert states == {"broken": "failed", "after-broken": "blocked", "independent": "done"}
    failure = next(m for m in messages if m.startswith("FAILED"))
    assert "broken/log.txt" in failure and "missing.zip: no such checkpoint" in failure
    assert "mouse-lift" in (tmp_path / "independent" / "log.txt").read_text()
    assert json.loads((tmp_path / "independent" / "run.json").read_text())["kind"] == "train"
    # `experiment status` shows where a training stands by its metrics; a run without them shows nothing
    assert re.fullmatch(r"iteration 1, 64 samples, det S 0\.\d{3}, \d+ samples/s", run_progress(tmp_path, plan.runs[2]))
    assert run_progress(tmp_path, plan.runs[0]) == ""


def test_only_runs_the_matching_runs_and_what_they_depend_on(tmp_path):
    """`experiment run --only PATTERNS`: e.g. the experts from scratch now, the fine-tunings once the prior is
    trained; a dependency of a selected run runs too, the rest stay pending, and a pattern matching nothing is
    refused before anything runs."""
    from myodex.experiments.jobs import EvalJob
    from myodex.experiments.runner import select_runs

    plan = Plan("custom", 1.0, ["mouse-lift"], runs=[
        Run("prior", EvalJob("missing.zip", out="prior/eval.json")),
        Run("ft-a", EvalJob("prior"), ("prior",)),
        Run("expert-a", EvalJob("missing.zip", out="expert-a/eval.json")),
    ])
    assert select_runs(plan) == {"prior", "ft-a", "expert-a"}
    assert select_runs(plan, ["ft-*"]) == {"ft-a", "prior"}
    assert select_runs(plan, ["expert-*", "nothing"]) == {"expert-a"}
    with pytest.raises(ValueError, match="--only ft-b matches no run of custom; its 3 runs are prior, ft-a"):
        select_runs(plan, ["ft-b"])
    messages = []
    states = run_plan(plan, tmp_path, log=messages.append, only=["expert-*"])
    assert states["expert-a"] == "failed" and states["prior"] == states["ft-a"] == "pending"
    assert not (tmp_path / "prior").exists() and "3 runs, 1 selected by --only, 0 of them already done" in messages[0]
    states = run_plan(plan, tmp_path, log=messages.append, only=["ft-*"])
    assert states == {"prior": "failed", "ft-a": "blocked", "expert-a": "failed"}


def test_an_interrupted_run_is_pending_again(tmp_path):
    run = Run("r", _tiny_train_job())
    (tmp_path / "r").mkdir()
    status = {"state": "running", "host": socket.gethostname(), "pid": os.getpid()}
    (tmp_path / "r" / "status.json").write_text(json.dumps(status))
    assert run_status(tmp_path, run) == "running"
    (tmp_path / "r" / "status.json").write_text(json.dumps({**status, "pid": 2**22 + 12345}))
    assert run_status(tmp_path, run) == "pending"


def test_a_killed_runner_stops_its_runs_at_their_checkpoints(tmp_path):
    """`kill` of the runner alone (a cluster's preemption): its runs get SIGTERM too, save their checkpoints
    and end, and the runner exits without a traceback; the runs are pending again, to resume."""
    import signal
    import subprocess
    import sys
    import time

    root = tmp_path / "smoke"
    command = [sys.executable, "-m", "myodex", "experiment", "run", "smoke", "--scale", "40", "--run-root", str(root),
               "--workers", "2"]
    runner = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(root.glob("*/config.json"))) < 2:  # both workers' trainings started
        time.sleep(0.1)
    runner.send_signal(signal.SIGTERM)
    _, err = runner.communicate(timeout=60)
    assert runner.returncode == 143 and "Traceback" not in err, err
    logs = [d.read_text() for d in root.glob("*/log.txt")]
    assert len(logs) == 2 and all("myodex: terminated (SIGTERM)" in log and "Traceback" not in log for log in logs)
    plan = plan_experiment("smoke", scale=40)
    assert {run_status(root, r) for r in plan.runs} == {"pending"}


def test_ctrl_c_of_a_ray_runner_cancels_its_runs(tmp_path):
    """On Ray, Ctrl-C of the driver cancels its runs' tasks instead of waiting for them to finish (it waited
    before), and leaves them pending, to resume from their last checkpoints."""
    pytest.importorskip("ray")
    import signal
    import subprocess
    import sys
    import time

    root = tmp_path / "smoke"
    command = [sys.executable, "-m", "myodex", "experiment", "run", "smoke", "--scale", "40", "--run-root", str(root),
               "--workers", "2", "--ray-address", "local"]
    # SIGINT back to its default in the child (a background test run inherits it ignored)
    runner = subprocess.Popen(command, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.time() + 120
    while time.time() < deadline and len(list(root.glob("*/config.json"))) < 2:  # both runs started
        time.sleep(0.1)
    runner.send_signal(signal.SIGINT)
    _, err = runner.communicate(timeout=60)
    assert runner.returncode == 130 and "myodex: interrupted" in err and "Traceback" not in err, err
    plan = plan_experiment("smoke", scale=40)
    assert {run_status(root, r) for r in plan.runs} == {"pending"}


def test_a_launcher_error_fails_that_run_with_its_message(tmp_path, monkeypatch):
    import myodex.experiments.runner as runner

    def broken(root, run, threads):
        raise OSError("no such interpreter")

    monkeypatch.setattr(runner, "execute", broken)
    messages = []
    plan = Plan("custom", 1.0, [], runs=[Run("a", _tiny_train_job())])
    assert run_plan(plan, tmp_path, log=messages.append) == {"a": "failed"}
    assert any("launcher error: OSError: no such interpreter" in m for m in messages)


def test_learning_study_plans_runs_with_env_overrides_and_a_name_pattern():
    """benchmarks/learning.py: --env reaches every run's config on top of the recipe, --name names the runs, and the
    plan of a committed run is exactly its config, so the study command resumes it."""
    import importlib.util
    from pathlib import Path

    from myodex.rl.config import TrainConfig

    root = Path(__file__).resolve().parents[1]
    spec = importlib.util.spec_from_file_location("learning_study", root / "benchmarks" / "learning.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    # the committed runs predate reference_anchor (they track the shipped references), so the study names it
    plan = study.plan(["shaped-grasp-arm-annealed"], ["duck-lift", "stamp-stamp1"], [0], 2_500_000, 10,
                      ["num_threads=1", "substeps=5", "reference_anchor=myosuite"], "collision-mass-annealed-4ms-{task}-s{seed}")
    assert [r.name for r in plan.runs] == ["collision-mass-annealed-4ms-duck-lift-s0", "collision-mass-annealed-4ms-stamp-stamp1-s0"]
    assert all(r.job.config.env.substeps == 5 and r.job.config.recipe == "shaped-grasp-arm-annealed" for r in plan.runs)
    record = root / "docs/results/learning/collision-mass-annealed-4ms-duck-lift-s0/config.json"
    assert plan.runs[0].job.config == TrainConfig.from_dict(json.loads(record.read_text()))
    default = study.plan(["paper"], ["duck-lift"], [1], 100_000, 10)
    assert default.runs[0].name == "paper-duck-lift-s1" and default.runs[0].job.config.env.substeps == 10
    stopping = study.plan(["paper"], ["duck-lift"], [1], 100_000, 10, stop_at_success=0.8, stop_at_lifted_success=0.5)
    assert stopping.runs[0].job.config.stop_rule == "det S >= 0.8, lifted S >= 0.5"
    # solved: S >= 0.8 and, where the reference lifts, lifted S >= 0.5 (a slide along the resting frames is not)
    row = {"success": 0.82, "lifted_success": 0.15}
    assert not study.is_solved(row) and study.is_solved({**row, "lifted_success": 0.5})
    assert study.is_solved({**row, "lifted_success": float("nan")}) and not study.is_solved({**row, "success": 0.79})


def test_a_saved_root_keeps_what_reports_and_resumes_and_drops_the_rest(tmp_path, capsys):
    """`myodex experiment save`: every run's small files and the analyses beside them; of the checkpoints only what a run
    not done needs: its own latest and milestones, what its job starts from (a run's latest, RUN/best, a named
    milestone) and the prior a started fine-tuning was pinned to. No tensorboard, replay buffer or other checkpoint.
    Saved again once everything is done, the copy loses its checkpoints; a swapped DEST (a live root) is refused."""
    from myodex.cli import main
    from myodex.experiments.jobs import DistillJob, EvalJob, FinetuneJob
    from myodex.experiments.runner import write_manifest
    from myodex.rl.config import DistillConfig

    root, dest = tmp_path / "root", tmp_path / "saved"
    plan = Plan("custom", 1.0, ["mouse-lift"], runs=[
        Run("prior", _tiny_train_job()),
        Run("ft-from-milestone", FinetuneJob("prior/checkpoints/iter_1.zip", "mouse-lift"), ("prior",)),
        Run("ft-going", FinetuneJob("prior", "mouse-lift", checkpoint_at=(1,)), ("prior",)),
        Run("ft-done", FinetuneJob("prior/best", "mouse-lift"), ("prior",)),
        Run("student", DistillJob(DistillConfig(experts=("prior",))), ("prior",)),
        Run("eval-best", EvalJob("prior/best"), ("prior",))])
    write_manifest(root, plan)

    def make_run(name, latest, state, config):
        run = root / name
        (run / "checkpoints").mkdir(parents=True)
        (run / "tensorboard").mkdir()
        (run / "tensorboard" / "events").write_bytes(b"x" * 1000)
        for iteration in range(latest + 1):
            (run / "checkpoints" / f"iter_{iteration}.zip").write_bytes(b"z")
        (run / "checkpoints" / "latest.json").write_text(json.dumps({"iteration": latest, "file": f"iter_{latest}.zip"}))
        (run / "metrics.csv").write_text(f"iteration\n{latest}\n")
        (run / "status.json").write_text(json.dumps({"state": state}))
        (run / "config.json").write_text(json.dumps(config))

    make_run("prior", 5, "done", {})
    (root / "prior" / "checkpoints" / "best.json").write_text(json.dumps({"iteration": 3, "file": "iter_3.zip", "success": 0.5}))
    make_run("ft-going", 3, "failed", {"init_from": "prior/checkpoints/iter_4.zip", "checkpoint_at": [1]})
    (root / "ft-going" / "replay_buffer_iter_3.pkl").write_bytes(b"r")
    make_run("ft-done", 2, "done", {"init_from": "prior/checkpoints/iter_3.zip"})
    (root / "student").mkdir()
    (root / "student" / "config.json").write_text(json.dumps({"distill": {}}))  # a distillation has no init_from
    (root / "synergy").mkdir()
    (root / "synergy" / "synergy.json").write_text("{}")
    (root / "stray-run").mkdir()
    (root / "stray-run" / "run.json").write_text("{}")

    assert main(["experiment", "save", str(root), str(dest)]) == 0
    out = capsys.readouterr().out
    assert "saved 4 runs" in out and "6 checkpoint(s) kept" in out and "not saved: stray-run" in out
    kept = {p.relative_to(dest).as_posix() for p in dest.rglob("*") if p.is_file()}
    checkpoints = {p for p in kept if "/checkpoints/" in p}
    assert checkpoints == {"prior/checkpoints/iter_1.zip", "prior/checkpoints/iter_3.zip", "prior/checkpoints/iter_4.zip",
                           "prior/checkpoints/iter_5.zip", "prior/checkpoints/latest.json", "prior/checkpoints/best.json",
                           "ft-going/checkpoints/iter_1.zip", "ft-going/checkpoints/iter_3.zip",
                           "ft-going/checkpoints/latest.json"}
    assert {"experiment.json", "synergy/synergy.json", "ft-done/metrics.csv", "ft-going/status.json"} <= kept
    assert not any("tensorboard" in p or p.endswith(".pkl") or p.startswith("stray-run") for p in kept)
    assert plan_status(dest, plan) == plan_status(root, plan)

    for name in ("ft-going", "student"):
        (root / name / "status.json").write_text(json.dumps({"state": "done"}))
    for name in ("ft-from-milestone", "eval-best"):
        (root / name).mkdir()
        (root / name / "status.json").write_text(json.dumps({"state": "done"}))
    from myodex.experiments.archive import save_root

    again = save_root(root, dest)
    assert again.checkpoints == [] and len(again.removed) == 9 and again.skipped == ["stray-run"]
    assert not any((dest / name / "checkpoints").exists() for name in ("prior", "ft-done", "ft-going"))
    assert json.loads((dest / "ft-going" / "status.json").read_text())["state"] == "done"
    with pytest.raises(ValueError, match="tensorboard"):
        save_root(dest, root)  # the arguments swapped: the live root is not overwritten
    assert (root / "prior" / "checkpoints" / "iter_0.zip").exists()
    for target in (root / "copy", tmp_path):
        with pytest.raises(ValueError, match="outside it"):
            save_root(root, target)
    with pytest.raises(FileNotFoundError, match="not an experiment run root"):
        save_root(dest / "prior", tmp_path / "elsewhere")


def test_the_report_sets_myodex_against_each_learner_as_the_paper_claims():
    """Solved counts over the tasks both learners finished, speed to 0.8 over the tasks both solved, and the
    paper's ratios (37/22 solved, 5.7k/1.9k iterations) beside them; a task one learner has not finished is left out."""
    from myodex.experiments.report import _myodex_ratios
    from myodex.experiments.specs import PAPER_ADROITDEX, PAPER_TRANSFER

    def curve(*successes):
        return [{"iteration": 10 * k, "success": s, "mode": "deterministic"} for k, s in enumerate(successes)]

    curves = {"expert": {"a": curve(0.1, 0.5, 0.9), "b": curve(0.1, 0.2), "c": curve(0.9)},
              "myodex": {"a": curve(0.9), "b": curve(0.3, 0.85), "c": curve(0.1)}}
    finished = {"expert": {"a": True, "b": True, "c": False}, "myodex": {"a": True, "b": True, "c": True}}
    lines = _myodex_ratios(curves, finished, PAPER_TRANSFER)
    assert lines[0] == ("- MyoDex against expert on the 2 task(s) both finished: solved 2 against 1 (2.00x); to 0.8 in 0 "
                        "against 20 iterations on the 1 task(s) both solved (MyoDex at its first evaluation) (paper: 1.68x the "
                        "solved count; 3.0x as fast, each learner's mean iterations over its own solved tasks).")
    curves["myodex"]["a"] = curve(0.1, 0.8)
    assert "to 0.8 in 10 against 20 iterations on the 1 task(s) both solved (2.00x as fast)" in _myodex_ratios(
        curves, finished, PAPER_TRANSFER)[0]
    assert _myodex_ratios({"expert": curves["expert"]}, finished, PAPER_TRANSFER) == []
    adroit = _myodex_ratios(curves, finished, PAPER_ADROITDEX, "AdroitDex")[0]  # the paper's 10M against PGDM's 50M
    assert adroit.startswith("- AdroitDex against expert") and adroit.endswith("(paper: 5x fewer steps to the same success).")
