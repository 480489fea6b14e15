"""The Ray path as a cluster user meets it: a real head and a second node started with ``ray start``
on this machine (loopback only). The smoke spec spreads over both nodes, and a worker killed in the
middle of a run is retried by Ray, the retry resuming the run from its last checkpoint.

Slow (a few minutes on 2 cores): ``pytest -m slow tests/test_cluster.py``.
"""

import json
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from myodex.experiments.jobs import TrainJob
from myodex.experiments.runner import run_plan
from myodex.experiments.specs import Plan, Run, plan_experiment
from myodex.rl.recipes import get_recipe

pytestmark = pytest.mark.slow
RAY = str(Path(sys.executable).with_name("ray"))


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def cluster():
    ray = pytest.importorskip("ray")
    port = _free_port()
    common = ["--node-ip-address", "127.0.0.1", "--num-cpus", "1", "--disable-usage-stats"]
    subprocess.run([RAY, "start", "--head", "--port", str(port), "--include-dashboard", "false", *common],
                   check=True, capture_output=True)
    try:
        subprocess.run([RAY, "start", "--address", f"127.0.0.1:{port}", *common], check=True, capture_output=True)
        yield f"127.0.0.1:{port}"
    finally:
        ray.shutdown()
        subprocess.run([RAY, "stop", "--force"], capture_output=True)


def _nodes(log: Path) -> set[str]:
    return {line.split("]")[0].removeprefix("[ray node ") for line in log.read_text().splitlines()
            if line.startswith("[ray node ")}


def test_smoke_spec_runs_on_both_nodes_of_a_real_cluster(cluster, tmp_path):
    root = tmp_path / "smoke"
    messages = []
    states = run_plan(plan_experiment("smoke"), root, workers=2, ray_address=cluster, log=messages.append)
    assert set(states.values()) == {"done"}, "\n".join(messages)
    used = set().union(*(_nodes(root / name / "log.txt") for name in states))
    assert len(used) == 2, f"runs were not spread over both nodes: {used}"


def test_a_worker_killed_mid_run_is_retried_and_the_run_resumes(cluster, tmp_path):
    import psutil

    config = get_recipe("paper").train_config("mouse-lift", iterations=12, ppo=("samples_per_iteration=64", "batch_size=32"),
                                              num_envs=4, eval_every=4, eval_episodes=1, checkpoint_every=1)
    plan = Plan("custom", 1.0, ["mouse-lift"], runs=[Run("victim", TrainJob(config))])
    result = {}
    driver = threading.Thread(target=lambda: result.update(run_plan(plan, tmp_path, ray_address=cluster, log=print)))
    driver.start()
    checkpoints = tmp_path / "victim" / "checkpoints"
    deadline = time.time() + 900
    while not (checkpoints / "iter_2.zip").exists():
        assert time.time() < deadline and driver.is_alive(), "the run never reached its second checkpoint"
        time.sleep(0.5)
    runs = [p for p in psutil.process_iter(["cmdline"]) if p.info["cmdline"] and "victim" in p.info["cmdline"]
            and "run" in p.info["cmdline"]]
    assert len(runs) == 1
    runs[0].parent().kill()  # the Ray worker executing the task
    driver.join(timeout=1800)
    assert result == {"victim": "done"}
    log = (tmp_path / "victim" / "log.txt").read_text()
    assert log.count("$ ") == 2  # the first attempt and Ray's retry
    metrics = (tmp_path / "victim" / "metrics.csv").read_text().splitlines()
    iterations = [int(line.split(",")[0]) for line in metrics[1:]]
    assert iterations[-1] == 12 and len(iterations) == len(set(zip(iterations, [l.split(",")[3] for l in metrics[1:]])))
    assert json.loads((checkpoints / "latest.json").read_text())["iteration"] == 12
