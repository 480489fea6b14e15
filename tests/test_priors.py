"""Shipped policies: found by name wherever a checkpoint is accepted, verified, and they still work."""

import json
import shutil
import zipfile

import numpy as np
import pytest

import myodex
from myodex.rl import priors
from myodex.rl.checkpoint import CheckpointError
from myodex.rl.run_dir import resolve_checkpoint
from myodex.tasks import get_task

SHIPPED = "duck-lift-expert"


@pytest.fixture
def package_copy(tmp_path, monkeypatch):
    """The shipped policies copied to a folder the test may damage."""
    folder = tmp_path / "policies"
    shutil.copytree(priors.POLICY_DIR, folder)
    monkeypatch.setattr(priors, "POLICY_DIR", folder)
    monkeypatch.setattr(priors, "INDEX_FILE", folder / "index.json")
    priors.shipped_policies.cache_clear()
    yield folder
    priors.shipped_policies.cache_clear()


def test_the_shipped_duck_expert_still_solves_its_task():
    from myodex.rl.evaluation import evaluate

    policy = myodex.load_prior(SHIPPED)
    assert policy.train_config.tasks == "duck-lift"
    row, = evaluate(policy, [get_task("duck-lift")], episodes=1, modes=("deterministic",))
    assert row["success"] >= 0.9 and row["max_lift"] > 0.05  # measured: S 1.000, lift 9.1 cm


def test_a_shipped_name_resolves_unless_a_path_of_that_name_exists(tmp_path, monkeypatch):
    assert resolve_checkpoint(SHIPPED) == priors.POLICY_DIR / "duck-lift-expert.zip"
    assert priors.shipped_name_of(resolve_checkpoint(SHIPPED)) == SHIPPED
    monkeypatch.chdir(tmp_path)
    local = tmp_path / SHIPPED
    local.mkdir()
    with pytest.raises(CheckpointError, match="no checkpoint yet"):  # the local directory wins
        resolve_checkpoint(SHIPPED)
    with pytest.raises(CheckpointError, match=f"no shipped policy 'nope'.*{SHIPPED}"):
        myodex.load_prior("nope")
    with pytest.raises(CheckpointError, match=f"no such checkpoint file \\(shipped policies: {SHIPPED}"):
        myodex.rl.policy.TrainedPolicy.load("nope.zip")


def test_missing_or_corrupt_package_data_is_named(package_copy):
    path = package_copy / "duck-lift-expert.zip"
    data = bytearray(path.read_bytes())
    data[len(data) // 2] ^= 0xFF
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=f"{SHIPPED}.*corrupt.*myodex {myodex.__version__}.*reinstall"):
        myodex.load_prior(SHIPPED)
    path.unlink()
    with pytest.raises(CheckpointError, match="missing from this install.*reinstall"):
        myodex.load_prior(SHIPPED)
    (package_copy / "index.json").write_text("{not json")
    priors.shipped_policies.cache_clear()
    with pytest.raises(CheckpointError, match="unreadable index"):
        priors.shipped_policies()


def test_a_newer_checkpoint_format_names_both_versions(package_copy):
    path = package_copy / "duck-lift-expert.zip"
    with zipfile.ZipFile(path) as source:
        members = {name: source.read(name) for name in source.namelist()}
    header = json.loads(members["checkpoint.json"])
    header["format"], header["config"]["myodex_version"] = "myodex-checkpoint-99", "9.0.0"
    members["checkpoint.json"] = json.dumps(header).encode()
    with zipfile.ZipFile(path, "w") as target:
        for name, payload in members.items():
            target.writestr(name, payload)
    index = json.loads((package_copy / "index.json").read_text())
    index[SHIPPED]["sha256"] = __import__("hashlib").sha256(path.read_bytes()).hexdigest()
    (package_copy / "index.json").write_text(json.dumps(index))
    priors.shipped_policies.cache_clear()
    with pytest.raises(CheckpointError, match="myodex-checkpoint-99.*written by myodex 9.0.0.*install the myodex"):
        myodex.load_prior(SHIPPED)


def test_acting_on_another_observation_layout_is_refused():
    policy = myodex.load_prior(SHIPPED)
    width = policy.stats.mean.shape[0]
    with pytest.raises(ValueError, match=f"observes {width} floats, this observation has {width + 39}"):
        policy.act(np.zeros((1, width + 39)), True, np.random.default_rng(0))


def test_finetuning_from_a_shipped_name_records_the_name(tmp_path):
    from myodex.experiments.jobs import FinetuneJob, execute, relative_to_root

    run_dir = tmp_path / "ft"
    job = FinetuneJob(prior=relative_to_root(SHIPPED, run_dir), task="mouse-lift", iterations=1, num_envs=4,
                      eval_every=0, ppo=("samples_per_iteration=64", "batch_size=32", "n_epochs=1"))
    assert job.prior == SHIPPED
    execute(job, run_dir, progress=False)
    config = json.loads((run_dir / "config.json").read_text())
    assert config["init_from"] == SHIPPED and config["tasks"] == "mouse-lift" and config["recipe"] == "annealed"
    assert (run_dir / "checkpoints" / "iter_1.zip").is_file()


def test_the_shipped_myodex14_prior_is_the_multi_task_policy_on_its_14_tasks():
    """The prior the transfer experiment fine-tunes (docs/prior.md): the default recipe's 5M-sample run on
    myodex14 at its 4 ms step, acting on a myodex14 environment's observations."""
    from myodex.env import MyoDexVecEnv
    from myodex.rl.recipes import DEFAULT_RECIPE
    from myodex.tasks import resolve_tasks

    policy = myodex.load_prior("myodex14")
    assert policy.iteration == 1221 and policy.header["samples"] == 1221 * 4096
    assert policy.train_config.recipe == DEFAULT_RECIPE and policy.train_config.env.substeps == 5
    assert policy.header["config"]["task_names"] == [t.name for t in resolve_tasks("myodex14")]
    env = MyoDexVecEnv(resolve_tasks("cup-drink1"), policy.train_config.env)
    action = policy.act(env.reset(), True, np.random.default_rng(0))
    env.close()
    assert action.shape == (1, 45) and np.all(np.isfinite(action))
