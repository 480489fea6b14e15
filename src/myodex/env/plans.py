"""Plans: open-loop action sequences in a task's action space (made by ``myodex plan``, ``rl.planning``), stored
as .npz with their metadata. The environment reads them for ``EnvConfig.action_plan`` (action 0 plays the plan);
training reads them as demonstrations."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np


@dataclass
class Plan:
    task: str
    actions: np.ndarray  # (horizon, action size): played at steps 0, 1, ... of an episode from t = 0
    success: float
    max_lift: float
    lifted_success: float
    score: float
    rollouts: int
    seconds: float
    env: dict  # the EnvConfig the plan was made for (asdict)
    samples: int = 0  # environment steps the search played, each rollout at its full length (0: made before)

    def save(self, path: str | Path) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        meta = {k: v for k, v in asdict(self).items() if k != "actions"}
        np.savez_compressed(path, actions=self.actions, meta=json.dumps(meta))
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Plan":
        try:
            with np.load(path) as data:
                return cls(actions=data["actions"], **json.loads(str(data["meta"])))
        except (OSError, KeyError, ValueError) as error:
            raise ValueError(f"{path}: not a myodex plan ({error})") from None


def load_plans(location: str | Path) -> dict[str, Plan]:
    """The plans at ``location`` by task: one plan file, or a directory whose every ``*.npz`` is one (two for one
    task are an error). Relative paths are read from the working directory, as every path on the command line."""
    path = Path(location)
    if path.is_dir():
        files = sorted(path.glob("*.npz"))
        if not files:
            raise ValueError(f"action_plan {location!r}: the directory holds no plan (.npz from myodex plan)")
    elif path.is_file():
        files = [path]
    else:
        raise ValueError(f"action_plan {location!r}: no such file or directory (relative paths are read from the "
                         f"working directory: run from where the run was started, or give an absolute path)")
    plans: dict[str, Plan] = {}
    for file in files:
        plan = Plan.load(file)
        if plan.task in plans:
            raise ValueError(f"action_plan {location!r}: two plans for {plan.task}; keep one per task")
        plans[plan.task] = plan
    return plans
