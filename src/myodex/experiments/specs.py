"""The paper's experiments as run graphs. A spec expands, for a budget ``scale`` (a fraction of the
paper's iterations and dataset sizes), into named runs (typed jobs, ``myodex.experiments.jobs``, each
with its own directory under the run root) with dependencies, plus the comparisons the report draws
from them.

Run names are stable, so specs that share a run (the MyoDex prior, the experts, the student) reuse it
when they share a run root.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

from myodex.experiments.jobs import DistillJob, EvalJob, FinetuneJob, Job, TrainJob
from myodex.rl.config import PAPER_ITERATIONS, DistillConfig
from myodex.rl.recipes import DEFAULT_RECIPE, default_recipe, get_recipe
from myodex.tasks import UnknownTaskError, resolve_tasks, task_sets

PAPER_PRETRAIN = PAPER_FINETUNE = PAPER_ITERATIONS  # the prior; the experts and fine-tunings
PAPER_CHECKPOINTS = (2_500, 7_500, 12_500, 37_500)
PAPER_SAMPLES_PER_EXPERT = 1_000_000
PAPER_MILESTONES = (1_000, 2_000, 3_000)  # the appendix table's success columns
ROBUSTNESS_NOISE_MM = (0, 10, 20, 40, 60, 80, 100)


def _paper_transfer(solved: int, success: float, success_std: float, iterations: int, iterations_std: int,
                    tasks: int = 43) -> dict[str, Any]:
    """One learner's row of the paper's transfer table: as the report prints it, and the solved count and mean
    iterations as numbers for the ratios it sets beside ours."""
    return {"solved": f"{100 * solved / tasks:.0f}% ({solved}/{tasks})", "success": f"{success:.2f} ± {success_std:.2f}",
            "iterations_to_solve": f"{iterations / 1000:.1f}k ± {iterations_std / 1000:.1f}k",
            "solved_count": solved, "mean_iterations": iterations}


# The paper's numbers the report prints beside ours.
PAPER_TRANSFER = {  # table "transfer statistics on unseen (43) tasks", at 12.5k iterations
    "expert": _paper_transfer(22, 0.69, 0.30, 5700, 1500),
    "student": _paper_transfer(13, 0.54, 0.35, 7700, 1900),
    "myodex": _paper_transfer(37, 0.89, 0.25, 1900, 2100),
}
PAPER_NUM_TASKS = {  # table "fine-tuning statistics based on different MyoDex priors" (39 tasks)
    "myodex6": {"solved": "72% (28/39)", "success": "0.78 ± 0.32"},
    "myodex14": {"solved": "95% (37/39)", "success": "0.92 ± 0.21"},
    "myodex18": {"solved": "87% (34/39)", "success": "0.91 ± 0.2"},
}
PAPER_CHECKPOINT_SOLVED = {2_500: "98% (56/57)", 7_500: "91% (52/57)", 37_500: "61% (35/57)"}
PAPER_ADROITDEX = {  # section "AdroitDex": 34 unseen TCDM tasks, read off its figure; PGDM = experts from scratch
    "expert": {"success": "74.5% after ~50M steps (PGDM, 34 TCDM tasks)", "steps_to_success": 50_000_000},
    "myodex": {"success": "74.5% after ~10M steps (34 TCDM tasks)", "steps_to_success": 10_000_000},
}


@dataclass(frozen=True)
class Run:
    name: str  # also its directory under the run root
    job: Job  # what it does; paths relative to the run root
    deps: tuple[str, ...] = ()


@dataclass(frozen=True)
class Comparison:
    """Fine-tuning runs of several learners on the same tasks (one report section)."""

    section: str
    learners: dict[str, dict[str, str]]  # learner label -> task -> run name
    paper: dict[str, dict[str, Any]] = field(default_factory=dict)
    checkpoint_of: dict[str, int] = field(default_factory=dict)  # learner -> prior iteration (ablation)


@dataclass(frozen=True)
class Evaluation:
    section: str  # "zero-shot", "multi-task", "robustness"
    label: str
    run: str  # eval run whose directory holds eval.json
    noise_mm: float = 0.0


@dataclass(frozen=True)
class PlanOptions:
    """What a run root changes in its spec's runs, recorded in experiment.json so that later commands on
    the root plan the same runs. Paths are relative to the run root (a shipped policy's name stays a name)."""

    prior: str | None = None  # an existing myodex14 prior (checkpoint, run directory or shipped name), not trained here
    teachers: tuple[str, ...] = ()  # existing experts the myodex14 student is distilled from, instead of training 14
    env: tuple[str, ...] = ()  # EnvConfig overrides (KEY=VALUE) of every train and fine-tune run, e.g. substeps=5
    stop_at_success: float | None = None  # experts and fine-tunings end at this deterministic success ...
    stop_at_lifted_success: float | None = None  # ... and (if set) this success while the object is lifted
    reset_action_mean: bool = False  # fine-tunings start at action 0 on their source's features (--reset-action-mean)
    student: bool = True  # False: no distilled student (--no-student; the paper's AdroitDex comparison has none)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "PlanOptions":
        return cls(**{**data, "teachers": tuple(data.get("teachers", ())), "env": tuple(data.get("env", ()))})

    def describe(self) -> str:
        """One sentence for the report (empty: the spec as planned)."""
        parts = []
        if self.prior:
            parts.append(f"prior `{self.prior}` (not trained here)")
        if self.teachers:
            parts.append(f"student distilled from {len(self.teachers)} existing experts "
                         f"({', '.join(f'`{t}`' for t in self.teachers)})")
        if self.env:
            parts.append(f"env overrides {', '.join(self.env)}")
        if self.stop_at_success is not None:
            lifted = "" if self.stop_at_lifted_success is None else f" with lifted success {self.stop_at_lifted_success:g}"
            parts.append(f"experts and fine-tunings stop at deterministic success {self.stop_at_success:g}{lifted} "
                         "(their final success is the one they stopped at)")
        if self.reset_action_mean:
            parts.append("fine-tunings start with the action mean reset (--reset-action-mean)")
        if not self.student:
            parts.append("no distilled student (--no-student)")
        return "; ".join(parts)


@dataclass
class Plan:
    spec: str
    scale: float
    tasks: list[str]  # the spec's evaluation / fine-tuning tasks
    runs: list[Run] = field(default_factory=list)
    comparisons: list[Comparison] = field(default_factory=list)
    evaluations: list[Evaluation] = field(default_factory=list)
    budget: dict[str, int] = field(default_factory=dict)
    recipe: str = DEFAULT_RECIPE  # the recipe of every train and fine-tune run
    robot: str = "myohand"  # its runs' robot (the recipe's and the env overrides'): which paper numbers apply
    options: PlanOptions = field(default_factory=PlanOptions)

    @property
    def prior_name(self) -> str:
        """What the paper calls the prior on this robot."""
        return "AdroitDex" if self.robot == "adroit" else "MyoDex"

    @property
    def title(self) -> str:
        """The spec's title naming this root's learners: the prior by its name, no student under --no-student."""
        spec = SPECS[self.spec]
        title = spec.title.format(prior=self.prior_name, student=spec.student_in_title if self.options.student else "")
        return title if self.robot == "myohand" else f"{title} (on the {self.robot.capitalize()})"

    def add(self, run: Run) -> str:
        if run.name not in {r.name for r in self.runs}:
            self.runs.append(run)
        return run.name


class _Builder:
    """Shared run constructors, so every spec names and configures shared runs identically."""

    def __init__(self, plan: Plan, spec: "Spec", pretrain: int, finetune: int, samples: int):
        self.plan, self.spec = plan, spec
        self.pretrain, self.finetune, self.samples = pretrain, finetune, samples
        self.eval_every = max(1, finetune // 25)
        self.options = plan.options
        self.stop = dict(stop_at_success=self.options.stop_at_success,
                         stop_at_lifted_success=self.options.stop_at_lifted_success)
        self.external: dict[str, str] = {}  # a source that is no run of the plan -> the run name it stands for

    def _train(self, tasks: str, iterations: int, every: int, checkpoint_at: tuple[int, ...] = (), **stop) -> TrainJob:
        return TrainJob(get_recipe(self.plan.recipe).train_config(
            tasks, iterations=iterations, env=self.options.env, ppo=self.spec.ppo, eval_every=every,
            checkpoint_every=every, checkpoint_at=checkpoint_at, **stop, **self.spec.run_options))

    def _deps(self, source: str) -> tuple[str, ...]:
        return () if source in self.external else (source,)

    def expert(self, task: str) -> str:
        return self.plan.add(Run(f"expert-{task}", self._train(task, self.finetune, self.eval_every, **self.stop)))

    def prior(self, task_set: str, iterations: int | None = None, keep: tuple[int, ...] = (), suffix: str = "") -> str:
        """The prior's run name, or ``PlanOptions.prior`` for the myodex14 prior at the spec's own budget."""
        name = f"prior-{task_set.replace(',', '+')}{suffix}"
        if self.options.prior and task_set == "myodex14" and iterations is None and not suffix:
            self.external[self.options.prior] = name
            return self.options.prior
        iterations = iterations or self.pretrain
        job = self._train(task_set, iterations, max(1, iterations // 25), keep)
        return self.plan.add(Run(name, job))

    def student(self, task_set: str) -> str:
        """Distilled from experts trained here, or from ``PlanOptions.teachers`` for the myodex14 student."""
        if self.options.teachers and task_set == "myodex14":
            experts, deps = self.options.teachers, ()
        else:
            experts = deps = tuple(self.expert(t.name) for t in resolve_tasks(task_set))
        job = DistillJob(DistillConfig(experts=experts, samples_per_expert=self.samples))
        return self.plan.add(Run(f"student-{task_set.replace(',', '+')}", job, deps))

    def finetune_from(self, learner: str, source: str, task: str, checkpoint: str | None = None) -> str:
        prior = f"{source}/checkpoints/{checkpoint}" if checkpoint else source
        job = FinetuneJob(prior=prior, task=task, iterations=self.finetune, recipe=self.plan.recipe, env=self.options.env,
                          ppo=self.spec.ppo, reset_action_mean=self.options.reset_action_mean,
                          eval_every=self.eval_every, checkpoint_every=self.eval_every, **self.stop, **self.spec.run_options)
        return self.plan.add(Run(f"ft-{learner}-{task}", job, self._deps(source)))

    def evaluate(self, section: str, label: str, source: str, tasks: str, noise_mm: float = 0.0) -> None:
        name = (f"eval-{self.external.get(source, source)}-{section}"
                + (f"-noise{noise_mm:g}" if section == "robustness" else ""))
        job = EvalJob(checkpoint=source, tasks=tasks, obs_noise_mm=noise_mm, out=f"{name}/eval.json")
        self.plan.add(Run(name, job, self._deps(source)))
        self.plan.evaluations.append(Evaluation(section, label, name, noise_mm))


def _scaled(paper: int, scale: float) -> int:
    return max(1, round(paper * scale))


def _three_learners(b: _Builder, pretrain_tasks: str, tasks: list[str]) -> str:
    """Expert from scratch vs fine-tuned student (unless ``--no-student``) vs fine-tuned prior on ``tasks``;
    returns the prior."""
    prior = b.prior(pretrain_tasks)
    student = b.student(pretrain_tasks) if b.options.student else None
    names = ("expert", "student", "myodex") if student else ("expert", "myodex")
    learners: dict[str, dict[str, str]] = {name: {} for name in names}
    for t in tasks:  # run task by task, so that a root run part of the way has every learner on its first tasks
        learners["myodex"][t] = b.finetune_from("myodex", prior, t)
        learners["expert"][t] = b.expert(t)
        if student:
            learners["student"][t] = b.finetune_from("student", student, t)
    paper = PAPER_TRANSFER if b.plan.robot == "myohand" else PAPER_ADROITDEX
    b.plan.comparisons.append(Comparison("transfer", learners, paper=paper))
    return prior


def _transfer(b: _Builder, tasks: list[str]) -> None:
    _three_learners(b, "myodex14", tasks)


def _multitask(b: _Builder, tasks: list[str]) -> None:
    joined = ",".join(tasks)
    b.evaluate("multi-task", "myodex", b.prior("myodex14"), joined)
    if b.options.student:
        b.evaluate("multi-task", "student", b.student("myodex14"), joined)


def _checkpoints(b: _Builder, tasks: list[str]) -> None:
    keep = tuple(_scaled(c, b.plan.scale) for c in PAPER_CHECKPOINTS)
    prior = b.prior("myodex14", iterations=max(keep), keep=keep, suffix="-long")
    learners, checkpoint_of = {}, {}
    for paper_iteration, iteration in zip(PAPER_CHECKPOINTS, keep):
        label = f"prior@{paper_iteration // 100 / 10:g}k"
        learners[label] = {t: b.finetune_from(f"prior{iteration}", prior, t, f"iter_{iteration}.zip") for t in tasks}
        checkpoint_of[label] = paper_iteration
    b.plan.comparisons.append(Comparison("prior checkpoint", learners, checkpoint_of=checkpoint_of,
                                         paper={k: {"solved": PAPER_CHECKPOINT_SOLVED[v]} for k, v in checkpoint_of.items()
                                                if v in PAPER_CHECKPOINT_SOLVED}))


def _num_tasks(b: _Builder, tasks: list[str]) -> None:
    learners = {}
    for task_set in ("myodex6", "myodex14", "myodex18"):
        prior = b.prior(task_set)
        learners[task_set] = {t: b.finetune_from(prior.removeprefix("prior-"), prior, t) for t in tasks}
    b.plan.comparisons.append(Comparison("number of pre-training tasks", learners, paper=PAPER_NUM_TASKS))


def _diversity(b: _Builder, tasks: list[str]) -> None:
    learners = {}
    for task_set in ("alt-diverse14", "alt-homogeneous14"):
        prior = b.prior(task_set)
        learners[task_set] = {t: b.finetune_from(task_set, prior, t) for t in tasks}
    b.plan.comparisons.append(Comparison("task diversity", learners))


def _zero_shot(b: _Builder, tasks: list[str]) -> None:
    b.evaluate("zero-shot", "myodex", b.prior("myodex14"), ",".join(tasks))


def _robustness(b: _Builder, tasks: list[str]) -> None:
    prior = b.prior("myodex14")
    for noise in ROBUSTNESS_NOISE_MM:
        b.evaluate("robustness", "myodex", prior, ",".join(tasks), noise)


def _smoke(b: _Builder, tasks: list[str]) -> None:
    """Two experts, their student, a prior on the same two tasks, all three learners fine-tuned on
    one unseen task, zero-shot and robustness evaluations: the whole pipeline at a tiny budget."""
    prior = _three_learners(b, "cylindersmall-lift,phone-lift", tasks)
    joined = ",".join(tasks)
    b.evaluate("zero-shot", "myodex", prior, joined)
    for noise in (0, 50, 100):
        b.evaluate("robustness", "myodex", prior, joined, noise)


@dataclass(frozen=True)
class Spec:
    name: str
    title: str  # "{prior}": the prior's name on the plan's robot; "{student}": student_in_title, or "" without one
    default_tasks: str
    build: Callable[[_Builder, list[str]], None]
    base_scale: float = 1.0  # smoke: budgets are "paper x scale x base_scale"
    default_scale: float = 0.01
    run_options: dict[str, Any] = field(default_factory=dict)  # TrainConfig fields of every train / finetune run
    ppo: tuple[str, ...] = ()  # PPOConfig overrides of every train / finetune run
    student_in_title: str = ""  # the words of the title naming the distilled student

SPECS: dict[str, Spec] = {s.name: s for s in (
    Spec("transfer", "1. Transfer on unseen tasks: experts from scratch{student} vs fine-tuned {prior}", "ood43",
         _transfer, student_in_title=" vs fine-tuned student"),
    Spec("multitask", "2. Multi-task comparison on myodex14: {prior}{student}", "myodex14", _multitask,
         student_in_title=" vs the student"),
    Spec("checkpoints", "3. Prior checkpoint ablation: priors at 2.5k, 7.5k, 12.5k, 37.5k iterations", "paper57", _checkpoints),
    Spec("num-tasks", "4. Number of pre-training tasks: priors on 6, 14, 18 tasks", "heldout39", _num_tasks),
    Spec("diversity", "5. Task diversity: priors on the diverse vs the homogeneous alternative sets", "diversity-heldout", _diversity),
    Spec("zero-shot", "6. Zero-shot: the prior on unseen tasks without training", "ood43", _zero_shot),
    Spec("robustness", "7. Robustness: success vs noise on the observed object position", "myodex14", _robustness),
    Spec("smoke", "Smoke test: the whole pipeline at a tiny budget", "spheresmall-lift", _smoke,
         base_scale=2 / PAPER_FINETUNE, default_scale=1.0, run_options={"num_envs": 8, "eval_episodes": 2},
         ppo=("samples_per_iteration=512",)),
)}


def _diversity_heldout() -> list[str]:
    sets = task_sets()
    used = set(sets["alt-diverse14"]) | set(sets["alt-homogeneous14"]) | set(sets["myodex14"])
    return [t for t in sets["paper57"] if t not in used]


def plan_experiment(spec_name: str, scale: float | None = None, tasks: str | None = None,
                    recipe: str | None = None, options: PlanOptions | None = None) -> Plan:
    """Expand a spec at ``scale`` x the paper's budget (default: the spec's, 0.01 for the paper's
    experiments); ``tasks`` replaces its default task list; ``recipe`` trains and fine-tunes every learner
    (default: the default recipe of the robot the env overrides select; ``paper-myosuite`` is the paper's exact
    setup); ``options`` (an existing prior or teachers, env overrides, a stop rule) changes its runs."""
    if spec_name not in SPECS:
        import difflib

        close = difflib.get_close_matches(spec_name, list(SPECS), n=3, cutoff=0.3)
        raise UnknownTaskError(f"unknown experiment spec {spec_name!r}" + (f"; closest: {', '.join(close)}" if close else "")
                               + f". Specs: {', '.join(SPECS)}")
    spec = SPECS[spec_name]
    scale = spec.default_scale if scale is None else scale
    if scale <= 0:
        raise ValueError("--scale must be > 0 (1.0 is the paper's full budget)")
    if tasks:
        names = [t.name for t in resolve_tasks(tasks)]
    elif spec.default_tasks == "diversity-heldout":
        names = _diversity_heldout()
    else:
        names = [t.name for t in resolve_tasks(spec.default_tasks)]
    if options and options.teachers and not options.student:
        raise ValueError("--teachers are the experts of the distilled student, which --no-student leaves out: give one of them")
    effective = scale * spec.base_scale
    plan = Plan(spec_name, scale, names, options=options or PlanOptions())
    plan.recipe = get_recipe(recipe if recipe is not None else default_recipe(plan.options.env)).name
    builder = _Builder(plan, spec, _scaled(PAPER_PRETRAIN, effective), _scaled(PAPER_FINETUNE, effective),
                       max(1_000, round(PAPER_SAMPLES_PER_EXPERT * effective)))
    probe = get_recipe(plan.recipe).train_config("mouse-lift", 1, env=plan.options.env, ppo=spec.ppo)
    plan.robot, spi = probe.env.robot, probe.ppo.samples_per_iteration
    plan.budget = {"pretrain_iterations": builder.pretrain, "finetune_iterations": builder.finetune,
                   "samples_per_expert": builder.samples, "samples_per_iteration": spi}
    spec.build(builder, names)
    distilled_here = any(r.name == "student-myodex14" and not r.deps for r in plan.runs)
    for flag, given, used, specs in (("--prior", plan.options.prior, builder.external, "transfer, multitask, zero-shot, robustness"),
                                     ("--teachers", plan.options.teachers, distilled_here, "transfer, multitask")):
        if given and not used:
            raise ValueError(f"spec {spec_name!r} has no myodex14 {flag.lstrip('-')} to replace ({flag} applies to {specs})")
    return plan
