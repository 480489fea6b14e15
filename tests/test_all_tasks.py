"""Every registered task resets and steps cleanly (in the spirit of MuJoCo Playground's per-env test),
and the single-task env passes gymnasium's own API checker.

All 95 tasks run together in one batched env (one environment per task, one physics thread): building
it compiles each object's scene once, which is most of the cost; the rollouts are a few steps each. The
tests are parametrised over the task names, so a failure names its task.

Kinematic playback of every task's full reference is covered by
``tests/test_env.py::test_kinematic_playback_of_every_task_is_perfect``; this file runs the physics.
"""

import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import myodex
from myodex.env import ACTION_SIZE, RewardConfig
from myodex.tasks import all_tasks

TASKS = sorted(all_tasks())
ZERO_STEPS = 3  # zero actions from the pre-grasp
RANDOM_STEPS = 5  # then uniform random actions in [-1, 1]


def test_the_registry_holds_the_95_myodm_tasks():
    assert len(TASKS) == 95 and len(set(TASKS)) == 95


@pytest.fixture(scope="module")
def rollouts():
    """Per task: every observation it produced, every reward, the episodes that ended, by phase."""
    vec = myodex.make_vec_env(TASKS, len(TASKS), seed=0, num_threads=1)
    assert [t.name for t in vec.env_tasks] == TASKS  # one environment per task, in order
    records = {name: {"observations": [], "rewards": [], "ended": []} for name in TASKS}

    def record(observation, reward=None, done=None, infos=None, phase="reset"):
        for i, name in enumerate(TASKS):
            rec = records[name]
            rec["observations"].append(observation[i])
            if reward is not None:
                rec["rewards"].append(reward[i])
            if done is not None and done[i]:
                rec["ended"].append((phase, infos[i]))
                rec["observations"].append(infos[i]["terminal_observation"])

    record(vec.reset())
    for _ in range(ZERO_STEPS):
        record(*vec.step(np.zeros((len(TASKS), ACTION_SIZE), dtype=np.float32)), phase="zero")
    rng = np.random.default_rng(0)
    for _ in range(RANDOM_STEPS):
        actions = rng.uniform(-1.0, 1.0, (len(TASKS), ACTION_SIZE)).astype(np.float32)
        record(*vec.step(actions), phase="random")
    return vec.observation_space, records


@pytest.mark.parametrize("task", TASKS)
def test_task_resets_and_steps_with_zero_and_random_actions(task, rollouts):
    space, records = rollouts
    rec = records[task]
    observations = np.array(rec["observations"])
    assert observations.shape[1:] == space.shape and observations.dtype == space.dtype == np.float32
    assert np.isfinite(observations).all(), f"non-finite observation entries {np.argwhere(~np.isfinite(observations))}"
    assert all(space.contains(o) for o in observations)
    rewards = np.array(rec["rewards"])
    assert rewards.shape == (ZERO_STEPS + RANDOM_STEPS,) and np.isfinite(rewards).all()
    # each default term is its scale times a value in [0, 1] (effort: [-1, 0]), so the reward is bounded
    scales = RewardConfig().scales()
    low, high = -scales["effort"], sum(v for k, v in scales.items() if k != "effort")
    assert np.all(rewards >= low - 1e-6) and np.all(rewards <= high + 1e-6), rewards
    # the pre-grasp is a valid start: zero actions do not end the episode in its first steps
    assert not [phase for phase, _ in rec["ended"] if phase == "zero"], rec["ended"]
    for phase, info in rec["ended"]:  # random actions may end an episode (hand or object out of reach)
        assert not info["physics_failure"], (phase, info)
        metrics = info["episode_metrics"]
        assert 0.0 <= metrics["success"] <= 1.0 and np.isfinite(metrics["object_error"]), metrics
        assert 1 <= metrics["episode_length"] <= ZERO_STEPS + RANDOM_STEPS, metrics


# gymnasium's checker warns about unbounded Box observations (the observation is a vector of
# unnormalised physical features, so (-inf, inf) is the honest space) and cannot try render modes on
# an env built without gymnasium.make (there are none); any other warning fails the test.
EXPECTED_CHECKER_WARNINGS = (
    "A Box observation space minimum value is -infinity",
    "A Box observation space maximum value is infinity",
    "Not able to test alternative render modes due to the environment not having a spec",
)


def test_gymnasium_env_checker_passes_on_make_env():
    env = myodex.make_env("mouse-lift", seed=0)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        check_env(env)  # reset/step signatures, space membership, seeding determinism, close
    unexpected = [str(w.message) for w in caught if not any(text in str(w.message) for text in EXPECTED_CHECKER_WARNINGS)]
    assert not unexpected
