"""Runs a plan's runs in dependency order, each as a ``myodex`` subprocess in its own directory
under the run root, locally (a pool of ``workers``) or as Ray tasks (``ray_address``: a cluster
address, or ``"local"`` to start Ray on this machine).

State lives in files, so the runner is idempotent: ``<run>/status.json`` says done, failed or
running (with the driver's host and pid). Done runs are skipped; failed and interrupted ones are
run again, and since every myodex command resumes its own run directory, an interrupted training
continues from its last checkpoint. A failed run is reported with its log; runs that depend on it
are reported as blocked and everything independent goes on.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import asdict
from fnmatch import fnmatch
from pathlib import Path
from typing import Callable, Sequence

from myodex.experiments.jobs import job_from_dict, job_to_dict, store_job
from myodex.experiments.specs import Comparison, Evaluation, Plan, PlanOptions, Run
from myodex.system import usable_cores, write_atomic

MANIFEST = "experiment.json"
RECIPE_OF_OLDER_ROOTS = "paper"  # the default recipe when manifests did not record one
STATES = ("done", "running", "failed", "blocked", "pending")


def run_status(root: Path, run: Run) -> str:
    """done / running / failed / pending (never started, or interrupted: its driver is gone)."""
    path = root / run.name / "status.json"
    if not path.exists():
        return "pending"
    try:
        status = json.loads(path.read_text())
    except json.JSONDecodeError:
        return "pending"
    if status.get("state") == "running":
        alive = status.get("host") == socket.gethostname() and _pid_alive(status.get("pid", -1))
        return "running" if alive else "pending"
    return status.get("state", "pending")


def run_progress(root: Path, run: Run) -> str:
    """Where a training run stands by its metrics: its last evaluated iteration, samples, mean deterministic S
    over its tasks and training rate, samples per second of its wall time so far ("" before its first
    evaluation, or for a run that writes no metrics)."""
    from myodex.rl.run_dir import RunDirectory

    rows = [r for r in RunDirectory(root / run.name).read_metrics() if r["mode"] == "deterministic"]
    if not rows:
        return ""
    last = [r for r in rows if r["iteration"] == rows[-1]["iteration"]]
    success = sum(r["success"] for r in last) / len(last)
    rate = last[0]["samples"] / last[0]["wall_time_s"] if last[0]["wall_time_s"] > 0 else 0.0
    return f"iteration {last[0]['iteration']}, {last[0]['samples']:,} samples, det S {success:.3f}, {rate:.0f} samples/s"


def plan_status(root: Path, plan: Plan) -> dict[str, str]:
    return {run.name: run_status(root, run) for run in plan.runs}


def write_manifest(root: Path, plan: Plan) -> None:
    """The whole plan (every run's typed job, the comparisons and evaluations), so the report reads
    what was run instead of planning it again."""
    root.mkdir(parents=True, exist_ok=True)
    data = {"spec": plan.spec, "scale": plan.scale, "tasks": plan.tasks, "recipe": plan.recipe, "robot": plan.robot,
            "options": asdict(plan.options), "budget": plan.budget,
            "runs": [{"name": r.name, "deps": list(r.deps), **job_to_dict(r.job)} for r in plan.runs],
            "comparisons": [asdict(c) for c in plan.comparisons], "evaluations": [asdict(e) for e in plan.evaluations]}
    write_atomic(root / MANIFEST, json.dumps(data, indent=1).encode())


def read_manifest(root: Path) -> dict:
    path = Path(root) / MANIFEST
    if not path.exists():
        raise FileNotFoundError(f"{root} is not an experiment run root (no {MANIFEST}); run `myodex experiment run` first")
    return json.loads(path.read_text())


def read_plan(root: Path) -> Plan:
    """The plan a run root was last run with (its experiment.json)."""
    data = read_manifest(root)
    if any("kind" not in r for r in data["runs"]):
        raise ValueError(f"{Path(root) / MANIFEST} was written by an older myodex (runs as command lines); "
                         "run `myodex experiment run` on it once to rewrite it")
    runs = [Run(r["name"], job_from_dict(r), tuple(r["deps"])) for r in data["runs"]]
    comparisons = [Comparison(**c) for c in data.get("comparisons", [])]
    evaluations = [Evaluation(**e) for e in data.get("evaluations", [])]
    return Plan(data["spec"], data["scale"], data["tasks"], runs, comparisons, evaluations, data["budget"],
                data.get("recipe", RECIPE_OF_OLDER_ROOTS), data.get("robot", "myohand"),
                PlanOptions.from_dict(data.get("options", {})))


def execute(root: Path, run: Run, threads: int) -> int:
    """``myodex run <run>`` in ``root`` (output appended to ``<run>/log.txt``); its exit code."""
    directory = root / run.name
    directory.mkdir(parents=True, exist_ok=True)
    store_job(directory, run.job)
    command = [sys.executable, "-m", "myodex", "run", run.name, "--no-progress"]
    env = {**os.environ, "MYODEX_NUM_THREADS": str(threads), "OMP_NUM_THREADS": "1"}
    with open(directory / "log.txt", "a") as log:
        log.write(f"\n[{_node_name()}] $ {' '.join(command)}\n")
        log.flush()
        child = subprocess.Popen(command, cwd=root, stdout=log, stderr=subprocess.STDOUT, env=env,
                                 preexec_fn=_die_with_parent if sys.platform.startswith("linux") else None)
        _CHILDREN.add(child)
        try:
            return child.wait()
        finally:
            _CHILDREN.discard(child)


_CHILDREN: set[subprocess.Popen] = set()  # this process's running runs


def _local_launcher(root: Path, threads: int):
    """(launch, stop): each run a subprocess here; ``stop`` ends them as a Ctrl-C ends a training (each saves
    its checkpoint). A terminal's Ctrl-C reached them already; a ``kill`` of the runner alone did not, so after
    a grace of 2 s the ones still running get SIGTERM."""

    def stop() -> None:
        deadline = time.monotonic() + 2.0
        while _CHILDREN and time.monotonic() < deadline:
            time.sleep(0.1)
        for child in list(_CHILDREN):
            child.send_signal(signal.SIGTERM)

    return (lambda run: execute(root, run, threads)), stop


def _node_name() -> str:
    """Where a run executes: the Ray node (in a Ray worker) or the host, for its log."""
    ray = sys.modules.get("ray")
    if ray is not None and ray.is_initialized():
        return f"ray node {ray.get_runtime_context().get_node_id()[:12]} on {socket.gethostname()}"
    return socket.gethostname()


def _die_with_parent() -> None:
    """Linux: the run ends when its launcher dies (a Ray worker killed with its node), so a retry of
    the run never races an orphan in the same run directory."""
    import ctypes

    ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG


def _write_status(root: Path, run: Run, state: str, **extra) -> None:
    (root / run.name).mkdir(parents=True, exist_ok=True)
    data = {"state": state, "host": socket.gethostname(), "pid": os.getpid(), "time": time.strftime("%Y-%m-%d %H:%M:%S"), **extra}
    write_atomic(root / run.name / "status.json", json.dumps(data).encode())


def run_plan(plan: Plan, root: str | Path, workers: int = 1, ray_address: str | None = None,
             log: Callable[[str], None] = print, only: Sequence[str] = ()) -> dict[str, str]:
    """Run everything not done yet; returns the final state of every run.

    ``only``: name patterns (``fnmatch``, e.g. ``expert-*``) of the runs to run now, with the runs they
    depend on; the others keep their state (e.g. the experts from scratch while the prior trains elsewhere).
    """
    root = Path(root).resolve()
    selected = select_runs(plan, only)
    write_manifest(root, plan)
    threads = max(1, usable_cores() // workers)
    launch, stop = _ray_launcher(ray_address, root, threads) if ray_address else _local_launcher(root, threads)
    states = plan_status(root, plan)
    for name, state in states.items():
        if state == "running" and name in selected:
            raise RuntimeError(f"{root / name} is being run by another runner (status.json); wait for it or stop it")
    pending = [r for r in plan.runs if r.name in selected and states[r.name] != "done"]
    done = len(selected) - len(pending)
    chosen = f"{len(selected)} selected by --only, {done} of them" if only else str(done)
    log(f"{plan.spec} at scale {plan.scale:g}: {len(plan.runs)} runs, {chosen} already done, "
        f"{workers} worker(s){' on Ray' if ray_address else ''}")
    with ThreadPoolExecutor(max_workers=workers) as pool:
        try:
            _schedule(root, pending, states, pool, launch, workers, log)
        except KeyboardInterrupt:  # Ctrl-C or SIGTERM: the runs stop at their checkpoints, the pool waits for them
            stop()
            raise
    return states


def select_runs(plan: Plan, only: Sequence[str] = ()) -> set[str]:
    """The names of the runs matching any of ``only`` (every run if empty) and of everything they depend on."""
    if not only:
        return {run.name for run in plan.runs}
    by_name = {run.name: run for run in plan.runs}
    todo = [name for name in by_name if any(fnmatch(name, pattern) for pattern in only)]
    if not todo:
        names = ", ".join(list(by_name)[:6])
        raise ValueError(f"--only {','.join(only)} matches no run of {plan.spec}; its {len(by_name)} runs are "
                         f"{names}, ... (`myodex experiment status {plan.spec}` lists them)")
    selected: set[str] = set()
    while todo:
        name = todo.pop()
        if name not in selected:
            selected.add(name)
            todo.extend(by_name[name].deps)
    return selected


def _schedule(root: Path, pending: list[Run], states: dict[str, str], pool: ThreadPoolExecutor, launch,
              workers: int, log: Callable[[str], None]) -> None:
    """Start every run whose dependencies are done while a worker is free, until none is left."""
    running: dict = {}
    while pending or running:
        for run in list(pending):
            if any(states[d] in ("failed", "blocked") for d in run.deps):
                states[run.name] = "blocked"
                pending.remove(run)
                log(f"blocked  {run.name} (a dependency failed)")
            elif all(states[d] == "done" for d in run.deps) and len(running) < workers:
                pending.remove(run)
                states[run.name] = "running"
                _write_status(root, run, "running")
                log(f"start    {run.name} ({run.job.kind})")
                running[pool.submit(_timed, launch, run)] = run
        if not running:
            break
        finished, _ = wait(running, return_when=FIRST_COMPLETED)
        for future in finished:
            run = running.pop(future)
            code, seconds, launch_error = future.result()
            states[run.name] = "done" if code == 0 else "failed"
            _write_status(root, run, states[run.name], returncode=code, seconds=round(seconds, 1))
            if code == 0:
                log(f"done     {run.name} ({seconds:.0f} s)")
            else:
                detail = f"launcher error: {launch_error}" if launch_error else _tail(root / run.name / "log.txt")
                log(f"FAILED   {run.name} (exit {code}); log: {root / run.name / 'log.txt'}\n{detail}")


def _timed(launch, run: Run) -> tuple[int, float, str | None]:
    """(exit code, seconds, launcher error): a launcher failure (e.g. Ray lost a node) is that run's
    failure, not the runner's."""
    start = time.perf_counter()
    try:
        return launch(run), time.perf_counter() - start, None
    except Exception as error:  # noqa: BLE001
        return 1, time.perf_counter() - start, f"{type(error).__name__}: {error}"


def _ray_launcher(address: str, root: Path, threads: int):
    """(launch, stop). Each run is a Ray task (``threads`` CPUs) that runs the same subprocess on whichever node
    Ray picks; a cluster therefore needs the run root on a shared filesystem. A task whose worker or
    node dies is retried by Ray (twice), and the retry resumes the run from its last checkpoint."""
    import ray

    if not ray.is_initialized():
        if address == "local":
            ray.init(include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    # A task asking for more CPUs than any node has would wait forever: ask for what fits on one node.
    largest = max((n["Resources"].get("CPU", 0) for n in ray.nodes() if n["Alive"]), default=1)
    threads = max(1, min(threads, int(largest)))
    remote = ray.remote(num_cpus=threads, max_retries=2)(execute)
    tasks: set = set()

    def launch(run: Run) -> int:
        task = remote.remote(root, run, threads)
        tasks.add(task)
        try:
            return ray.get(task)
        finally:
            tasks.discard(task)

    def stop() -> None:
        """A forced cancel ends each run's worker and the run with it (it resumes from its last periodic
        checkpoint); cancelled tasks are not retried. Without it the pool would wait for the runs to finish."""
        for task in list(tasks):
            ray.cancel(task, force=True)

    return launch, stop


def _tail(path: Path, lines: int = 15) -> str:
    try:
        return "\n".join("    " + line for line in path.read_text().splitlines()[-lines:])
    except OSError:
        return "    (no log)"


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except (OSError, TypeError):
        return False
    return True
