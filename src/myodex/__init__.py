"""myodex: the MyoDM task suite and the MyoDex multi-task prior on the musculoskeletal MyoHand (and AdroitDex on Adroit)."""

from __future__ import annotations

import os
from typing import Any, Sequence

# MuJoCo picks its OpenGL backend when first imported: without a display, render offscreen on the
# CPU (Debian's libosmesa6). On a GPU machine set MUJOCO_GL=egl yourself.
if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "osmesa"

__version__ = "0.1.0"


def make_env(task: str, seed: int | None = None, **config: Any):
    """One gymnasium environment for ``task`` (e.g. ``"airplane-fly1"``); options as in ``EnvConfig``
    (``robot="adroit"`` for the Adroit hand)."""
    from myodex.env import EnvConfig, MyoDexEnv
    from myodex.overrides import override

    return MyoDexEnv(task, override(EnvConfig(), config), seed=seed)


def make_vec_env(tasks: str | Sequence[str], num_envs: int, seed: int = 0, **config: Any):
    """A batched ``MyoDexVecEnv``: ``tasks`` is a task, a set name (``myodex14``) or a list/comma list.

    Environments are spread evenly over the tasks, in contiguous blocks (``vec_env.env_tasks``).
    """
    from myodex.env import EnvConfig, MyoDexVecEnv
    from myodex.env.vec_env import assign_tasks
    from myodex.overrides import override
    from myodex.tasks import resolve_tasks

    return MyoDexVecEnv(assign_tasks(resolve_tasks(tasks), num_envs), override(EnvConfig(), config), seed=seed)


def load_prior(name: str):
    """A policy shipped with the package, as a ``TrainedPolicy`` (``myodex priors`` lists them)."""
    from myodex.rl.priors import load_prior as load

    return load(name)


def _register_gym_envs() -> None:
    """``myodex/<task>-v0`` (MyoHand) for every task, ``myodex/adroit-<task>-v0`` for every task with an
    Adroit pre-grasp."""
    import gymnasium as gym

    from myodex.robots import adroit_pregrasps
    from myodex.tasks import all_tasks

    ids = {f"myodex/{name}-v0": {"task": name} for name in all_tasks()}
    ids.update({f"myodex/adroit-{name}-v0": {"task": name, "robot": "adroit"} for name in adroit_pregrasps()})
    for env_id, kwargs in ids.items():
        if env_id not in gym.registry:  # episodes end themselves at the end of the reference
            gym.register(id=env_id, entry_point="myodex.env.gym_env:MyoDexEnv", kwargs=kwargs)


_register_gym_envs()

__all__ = ["make_env", "make_vec_env", "load_prior", "__version__"]
