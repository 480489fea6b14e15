"""The Markdown report of an experiment run root: the paper's tables with our numbers beside the
paper's (and the budget used), and PNG figures (fine-tuning curves mean +- std per learner, success
vs prior checkpoint, success vs observation noise)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from myodex.env.config import EnvConfig
from myodex.experiments.runner import plan_status, read_plan
from myodex.experiments.specs import PAPER_FINETUNE, PAPER_MILESTONES, Comparison, Plan
from myodex.rl.run_dir import RunDirectory

SOLVED_AT = EnvConfig().solved_success


def iterations_to_solve(rows: list[dict[str, Any]], threshold: float = SOLVED_AT, mode: str = "deterministic") -> int | None:
    """First evaluated iteration whose mean success reaches ``threshold`` (None: never)."""
    for row in sorted((r for r in rows if r["mode"] == mode), key=lambda r: r["iteration"]):
        if row["success"] >= threshold:
            return int(row["iteration"])
    return None


def _curve(root: Path, run: str) -> list[dict[str, Any]]:
    return sorted((r for r in RunDirectory(root / run).read_metrics() if r["mode"] == "deterministic"),
                  key=lambda r: r["iteration"])


def _mean_std(values: list[float], fmt: str = "{:.2f}") -> str:
    if not values:
        return "—"
    return f"{fmt.format(np.mean(values))} ± {fmt.format(np.std(values))}"


def _value_at(curve: list[dict[str, Any]], iteration: int, key: str, finished: bool) -> float | None:
    """``key`` at the last evaluation up to ``iteration``; None before the first, or past the end of a run
    that has not finished."""
    before = [r for r in curve if r["iteration"] <= iteration]
    if not before or (not finished and curve[-1]["iteration"] < iteration):
        return None
    return before[-1][key]


def _myodex_ratios(curves: dict[str, dict[str, list]], finished: dict[str, dict[str, bool]],
                   paper: dict[str, dict[str, Any]], name: str = "MyoDex") -> list[str]:
    """The prior (``name``: MyoDex, or AdroitDex on the Adroit) against each other learner, as the paper's claim is
    put (solved counts, speed to 0.8): over the tasks both finished, and the mean iterations to 0.8 on the tasks both
    solved, with the paper's ratios."""
    if "myodex" not in curves:
        return []
    lines = []
    for other in (learner for learner in curves if learner != "myodex"):
        tasks = [t for t in curves["myodex"] if curves["myodex"][t] and curves[other].get(t)  # as the summary counts
                 and finished["myodex"].get(t) and finished[other].get(t)]
        its = {learner: {t: iterations_to_solve(curves[learner][t]) for t in tasks} for learner in ("myodex", other)}
        solved = {learner: sum(v is not None for v in its[learner].values()) for learner in its}
        both = [t for t in tasks if its["myodex"][t] is not None and its[other][t] is not None]
        text = (f"- {name} against {other} on the {len(tasks)} task(s) both finished: solved {solved['myodex']} against "
                f"{solved[other]}" + (f" ({solved['myodex'] / solved[other]:.2f}x)" if solved[other] else ""))
        if both:  # the ratio of the mean iterations, as the paper's 5.7k / 1.9k
            myodex_its, other_its = (np.mean([its[learner][t] for t in both]) for learner in ("myodex", other))
            text += (f"; to 0.8 in {myodex_its:.0f} against {other_its:.0f} iterations on the {len(both)} task(s) both solved"
                     + (f" ({other_its / myodex_its:.2f}x as fast)" if myodex_its else f" ({name} at its first evaluation)"))
        paper_myodex, paper_other = paper.get("myodex", {}), paper.get(other, {})
        if "solved_count" in paper_myodex and "solved_count" in paper_other:
            text += (f" (paper: {paper_myodex['solved_count'] / paper_other['solved_count']:.2f}x the solved count; "
                     f"{paper_other['mean_iterations'] / paper_myodex['mean_iterations']:.1f}x as fast, each learner's "
                     f"mean iterations over its own solved tasks)")
        if "steps_to_success" in paper_myodex and "steps_to_success" in paper_other:
            text += (f" (paper: {paper_other['steps_to_success'] / paper_myodex['steps_to_success']:.0f}x fewer steps "
                     f"to the same success)")
        lines.append(text + ".")
    return lines + [""]


def _comparison_section(root: Path, plan: Plan, comparison: Comparison, states: dict[str, str], out: Path,
                        figure_index: int) -> list[str]:
    import matplotlib.pyplot as plt

    budget = plan.budget["finetune_iterations"]
    scale = budget / PAPER_FINETUNE
    milestones = sorted({max(1, round(m * scale)) for m in PAPER_MILESTONES})
    lines = [f"## {comparison.section}", "",
             f"Fine-tuning budget: {budget} iterations per task (paper: {PAPER_FINETUNE}); "
             f"tasks: {len(plan.tasks)}. The summary counts the finished runs (solved: of those); the per-task table "
             f"shows every run so far. Success is the deterministic evaluation at the last iteration; "
             f"iterations to solve: first evaluation with success >= {SOLVED_AT}, samples to solve: those iterations' "
             f"samples ({plan.budget['samples_per_iteration']} per iteration).", ""]
    header = "| learner | solved | success | iterations to solve | samples to solve (M) |"
    if comparison.paper:
        header += " paper: solved | paper: success | paper: iterations to solve |"
    lines += [header, "|" + "---|" * (header.count("|") - 1)]
    curves = {learner: {task: _curve(root, run) for task, run in runs.items()} for learner, runs in comparison.learners.items()}
    finished = {learner: {task: states.get(run) == "done" for task, run in runs.items()}
                for learner, runs in comparison.learners.items()}
    finals: dict[str, list[float]] = {}
    for learner, by_task in curves.items():
        done = {t: c for t, c in by_task.items() if c and finished[learner][t]}
        final = [c[-1]["success"] for c in done.values()]
        solve = [iterations_to_solve(c) for c in done.values()]
        solved = [s for s in solve if s is not None]
        finals[learner] = final
        samples = [s * plan.budget["samples_per_iteration"] / 1e6 for s in solved]
        row = (f"| {learner} | {len(solved)}/{len(done)} ({100 * len(solved) / max(len(done), 1):.0f}%) | "
               f"{_mean_std(final)} | {_mean_std(solved, '{:.0f}')} | {_mean_std(samples)} |")
        if comparison.paper:
            paper = comparison.paper.get(learner, {})
            row += f" {paper.get('solved', '—')} | {paper.get('success', '—')} | {paper.get('iterations_to_solve', '—')} |"
        lines.append(row)
    lines.append("")
    lines += _myodex_ratios(curves, finished, comparison.paper, plan.prior_name)
    # Per-task table (the appendix's): success at the scaled 1k/2k/3k iterations and iterations to 0.8.
    learners = list(curves)
    head = "| task | " + " | ".join(f"{l} S@{m}" for l in learners for m in milestones) + " | " + \
        " | ".join(f"{l} it→0.8" for l in learners) + " |"
    lines += [f"Per task (S@N: success at iteration N, the paper's {', '.join(f'{m // 1000}k' for m in PAPER_MILESTONES)} scaled):", "",
              head, "|" + "---|" * (head.count("|") - 1)]
    for task in plan.tasks:
        cells = []
        for learner in learners:
            curve = curves[learner].get(task, [])
            values = [_value_at(curve, m, "success", finished[learner].get(task, False)) for m in milestones]
            cells += ["—" if v is None else f"{v:.2f}" for v in values]
        for learner in learners:
            curve = curves[learner].get(task, [])
            its = iterations_to_solve(curve) if curve else None
            cells.append("—" if its is None else str(its))
        lines.append(f"| {task} | " + " | ".join(cells) + " |")
    lines.append("")
    # Figure: mean +- std over tasks of success and object error, per learner. A finished run holds its last
    # evaluation to the end (one stopped at its stop rule keeps the success it stopped at); a running one
    # counts up to where it is.
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    for learner, by_task in curves.items():
        started = {t: c for t, c in by_task.items() if c}
        if not started:
            continue
        iterations = sorted({r["iteration"] for c in started.values() for r in c})
        for ax, key, scale_y in ((axes[0], "success", 1.0), (axes[1], "object_error", 100.0)):
            columns = [[_value_at(c, it, key, finished[learner][t]) for t, c in started.items()] for it in iterations]
            values = [np.array([v for v in column if v is not None]) * scale_y for column in columns]
            mean, std = np.array([v.mean() for v in values]), np.array([v.std() for v in values])
            ax.plot(iterations, mean, label=learner)
            ax.fill_between(iterations, mean - std, mean + std, alpha=0.2)
    axes[0].set_ylabel("success")
    axes[1].set_ylabel("object error (cm)")
    for ax in axes:
        ax.set_xlabel("fine-tuning iteration")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.suptitle(f"{comparison.section}: mean ± std over {len(plan.tasks)} task(s)")
    fig.tight_layout()
    name = f"fig{figure_index}_{comparison.section.replace(' ', '_')}_curves.png"
    fig.savefig(out / name, dpi=110)
    plt.close(fig)
    lines += [f"![{comparison.section} curves]({name})", ""]
    if comparison.checkpoint_of:
        fig, ax = plt.subplots(figsize=(5, 3.5))
        xs = [comparison.checkpoint_of[l] for l in finals]
        ax.errorbar(xs, [np.mean(v) if v else np.nan for v in finals.values()],
                    yerr=[np.std(v) if v else 0 for v in finals.values()], marker="o", capsize=3)
        ax.set_xlabel("prior checkpoint (paper iterations)")
        ax.set_ylabel("fine-tuned success")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        name = f"fig{figure_index}_success_vs_prior_checkpoint.png"
        fig.savefig(out / name, dpi=110)
        plt.close(fig)
        lines += [f"![success vs prior checkpoint]({name})", ""]
    return lines


def _evaluation_sections(root: Path, plan: Plan, out: Path) -> list[str]:
    import matplotlib.pyplot as plt

    lines: list[str] = []
    results = {}
    for ev in plan.evaluations:
        path = root / ev.run / "eval.json"
        results[ev.run] = json.loads(path.read_text()) if path.exists() else None
    zero = [ev for ev in plan.evaluations if ev.section == "zero-shot"]
    if zero:
        rows = results[zero[0].run]
        lines += ["## zero-shot", "", "The prior evaluated on tasks it never trained on (paper: success <= 10%, but the hand "
                  "grasps and lifts the unseen objects).", ""]
        lines += _eval_table(rows)
    multi = [ev for ev in plan.evaluations if ev.section == "multi-task"]
    if multi:
        lines += ["## multi-task", "", "| task | " + " | ".join(f"{ev.label} success" for ev in multi) + " |",
                  "|" + "---|" * (len(multi) + 1)]
        for task in plan.tasks:
            cells = []
            for ev in multi:
                row = next((r for r in results[ev.run] or [] if r["task"] == task), None)
                cells.append("—" if row is None else f"{row['success']:.2f}")
            lines.append(f"| {task} | " + " | ".join(cells) + " |")
        lines.append("")
    robust = [ev for ev in plan.evaluations if ev.section == "robustness"]
    if robust:
        noise = [ev.noise_mm for ev in robust]
        success = [np.mean([r["success"] for r in results[ev.run]]) if results[ev.run] else np.nan for ev in robust]
        lines += ["## robustness", "", "| object position noise (mm) | mean success |", "|---|---|"]
        lines += [f"| {n:g} | {'—' if np.isnan(s) else f'{s:.3f}'} |" for n, s in zip(noise, success)]
        fig, ax = plt.subplots(figsize=(5, 3.5))
        ax.plot(noise, success, marker="o")
        ax.set_xlabel("noise std on observed object position (mm)")
        ax.set_ylabel("mean success")
        ax.grid(alpha=0.3)
        fig.tight_layout()
        fig.savefig(out / "success_vs_noise.png", dpi=110)
        plt.close(fig)
        lines += ["", "![success vs noise](success_vs_noise.png)", ""]
    return lines


def _synergy_sections(root: Path, out: Path) -> list[str]:
    """Every ``synergy.json`` under the run root (written by ``myodex synergy --out ROOT/...``)."""
    import shutil

    lines: list[str] = []
    for index, path in enumerate(sorted(root.glob("**/synergy.json"))):
        data = json.loads(path.read_text())
        lines += [f"## muscle synergies ({path.parent.relative_to(root)})", "",
                  "| policy | tasks | k for VAF 80% | k for VAF 90% |", "|---|---|---|---|"]
        lines += [f"| {p['policy']} | {len(p['tasks'])} | {p['n_synergies_vaf80']} | {p['n_synergies_vaf90']} |" for p in data["policies"]]
        if data.get("similar_synergies_mean") is not None:
            lines += ["", f"Similar synergies between tasks: {data['similar_synergies_mean']:.2f} ± "
                      f"{data['similar_synergies_std']:.2f} (paper, 12 synergies: experts 1.86 ± 1.19, student 1.71 ± 1.29, "
                      "MyoDex 5.56 ± 1.59)."]
        for figure in sorted(path.parent.glob("*.png")):
            target = f"synergy{index}_{figure.name}"
            shutil.copyfile(figure, out / target)
            lines += ["", f"![{figure.stem}]({target})"]
        lines.append("")
    return lines


def _eval_table(rows: list[dict[str, Any]] | None) -> list[str]:
    if not rows:
        return ["(not run yet)", ""]
    lines = ["| task | success | object error (m) | orientation error (rad) | solved | max lift (m) | steps off table | lifted S |",
             "|---|---|---|---|---|---|---|---|"]
    lines += [f"| {r['task']} | {r['success']:.2f} | {r['object_error']:.4f} | {r['orientation_error']:.3f} | {r['solved']} | "
              f"{r.get('max_lift', float('nan')):.3f} | {r.get('steps_off_table', float('nan')):.1f} | "
              f"{r.get('lifted_success', float('nan')):.2f} |" for r in rows]
    lines += [f"| mean | {np.mean([r['success'] for r in rows]):.2f} | {np.mean([r['object_error'] for r in rows]):.4f} | "
              f"{np.mean([r['orientation_error'] for r in rows]):.3f} | {sum(r['solved'] for r in rows)}/{len(rows)} | "
              f"{np.nanmean([r.get('max_lift', np.nan) for r in rows]):.3f} | "
              f"{np.nanmean([r.get('steps_off_table', np.nan) for r in rows]):.1f} | "
              f"{np.nanmean([r.get('lifted_success', np.nan) for r in rows]):.2f} |", ""]
    return lines


def _budget_sentence(plan: Plan) -> str:
    """The budgets the root's runs were planned with (none for a root that only evaluates an existing prior)."""
    trains = any(run.job.kind in ("train", "finetune", "distill") for run in plan.runs)
    if not trains:
        return ""
    pretrain = "" if plan.options.prior else f"{plan.budget['pretrain_iterations']} pre-training and "
    student = f", {plan.budget['samples_per_expert']:,} samples per expert for the student" if plan.options.student else ""
    return (f"scale {plan.scale:g} of the paper's budget: {pretrain}{plan.budget['finetune_iterations']} fine-tuning "
            f"iterations of {plan.budget['samples_per_iteration']} samples{student}. ")


def write_report(root: str | Path, out: str | Path) -> Path:
    """``root``: an experiment run root (its experiment.json names the spec, scale and tasks)."""
    import matplotlib

    matplotlib.use("Agg")
    root, out = Path(root), Path(out)
    plan = read_plan(root)
    out.mkdir(parents=True, exist_ok=True)
    states = plan_status(root, plan)
    missing = [name for name, state in states.items() if state != "done"]
    lines = [f"# {plan.title}", "",
             f"Run root `{root}`; recipe `{plan.recipe}`; " + _budget_sentence(plan)
             + f"{len(plan.runs) - len(missing)}/{len(plan.runs)} runs done.", ""]
    options = plan.options.describe()
    if options:
        lines += [f"Options of this root: {options}.", ""]
    if missing:
        lines += ["Not done (their cells show —): " + ", ".join(f"{n} ({states[n]})" for n in missing), ""]
    for k, comparison in enumerate(plan.comparisons, 1):
        lines += _comparison_section(root, plan, comparison, states, out, k)
    lines += _evaluation_sections(root, plan, out)
    lines += _synergy_sections(root, out)
    report = out / "report.md"
    report.write_text("\n".join(lines) + "\n")
    return report
