"""The physics seam: a batch of MuJoCo simulations stepped in C across cores.

``RolloutBackend`` uses ``mujoco.rollout`` (a C thread pool; the GIL is released while it runs).
A GPU backend (MuJoCo Warp) only has to offer the same small surface: ``qpos``/``qvel``/``act``/
``time`` views, ``sensordata``, ``set_state``, ``restore`` and ``step``. Task logic never touches MuJoCo objects directly.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np
from mujoco import rollout

from myodex.system import usable_cores

_FULL = mujoco.mjtState.mjSTATE_FULLPHYSICS
_CTRL = mujoco.mjtState.mjSTATE_CTRL


def default_thread_count() -> int:
    """``MYODEX_NUM_THREADS`` if set (experiment workers share the machine), else the usable cores."""
    if os.environ.get("MYODEX_NUM_THREADS"):
        return int(os.environ["MYODEX_NUM_THREADS"])
    return usable_cores()


@dataclass
class _Group:
    """A contiguous run of environments that share one compiled model."""

    start: int
    stop: int
    models: list  # the shared model repeated (stop - start) times, as rollout expects
    datas: list  # one scratch MjData per worker thread


class RolloutBackend:
    """N independent simulations; environment i uses ``models[i]``.

    Environments sharing a model should be contiguous (the vector env arranges this): each run of
    one model is one rollout call, because MjData scratch buffers are sized for their own model.
    """

    def __init__(self, models: Sequence[mujoco.MjModel], num_threads: int | None = None):
        if not models:
            raise ValueError("need at least one model")
        self.models = list(models)
        first = self.models[0]
        for m in self.models:
            if (m.nq, m.nv, m.na, m.nu) != (first.nq, first.nv, first.na, first.nu):
                raise ValueError("all models in a batch must have the same nq, nv, na and nu")
        self.num_envs = len(self.models)
        self.nq, self.nv, self.na, self.nu = first.nq, first.nv, first.na, first.nu
        self.timestep = float(first.opt.timestep)
        self.num_threads = max(1, num_threads or default_thread_count())
        self._pool = rollout.Rollout(nthread=self.num_threads if self.num_threads > 1 else 0)
        self._groups = self._make_groups()
        nstate = mujoco.mj_stateSize(first, _FULL)
        self.state = np.zeros((self.num_envs, nstate))
        # FULLPHYSICS layout: time, qpos, qvel, act, then mocap/user/plugin state
        self._qpos = slice(1, 1 + self.nq)
        self._qvel = slice(self._qpos.stop, self._qpos.stop + self.nv)
        self._act = slice(self._qvel.stop, self._qvel.stop + self.na)
        # The model's sensors at the last MuJoCo step of each ``step`` (zero after ``set_state``).
        self.sensordata = np.zeros((self.num_envs, first.nsensordata))
        self._out: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}

    def _make_groups(self) -> list[_Group]:
        groups: list[_Group] = []
        datas_by_model: dict[int, list] = {}
        start = 0
        for i in range(1, self.num_envs + 1):
            if i == self.num_envs or self.models[i] is not self.models[start]:
                model = self.models[start]
                if id(model) not in datas_by_model:
                    datas_by_model[id(model)] = [mujoco.MjData(model) for _ in range(self.num_threads)]
                groups.append(_Group(start, i, [model] * (i - start), datas_by_model[id(model)]))
                start = i
        return groups

    @property
    def time(self) -> np.ndarray:
        return self.state[:, 0]

    @property
    def qpos(self) -> np.ndarray:
        return self.state[:, self._qpos]

    @property
    def qvel(self) -> np.ndarray:
        return self.state[:, self._qvel]

    @property
    def act(self) -> np.ndarray:
        return self.state[:, self._act]

    def set_state(self, env_ids: np.ndarray, qpos: np.ndarray) -> None:
        """Put some environments at ``qpos`` at rest: zero velocity and muscle activation, time 0."""
        self.state[env_ids] = 0.0
        self.state[env_ids, self._qpos] = qpos
        self.sensordata[env_ids] = 0.0

    def restore(self, env_ids: np.ndarray, states: np.ndarray) -> None:
        """Put some environments back at full physics states (rows of ``state``) saved earlier."""
        self.state[env_ids] = states
        self.sensordata[env_ids] = 0.0

    def step(self, ctrl: np.ndarray, substeps: int, env_ids: np.ndarray | None = None) -> np.ndarray:
        """Hold ``ctrl`` for ``substeps`` MuJoCo steps in every environment (or only in ``env_ids``).

        ``ctrl`` is (N, nu), or (len(env_ids), nu) with ``env_ids`` (sorted). Returns a bool mask, over
        the stepped environments, of those whose physics failed: a MuJoCo warning (rollout then
        freezes that environment, so its clock falls behind), an automatic reset inside MuJoCo (clock
        jumps back) or a non-finite state. The caller must reset those.
        """
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids, dtype=int)
        expected_time = self.state[ids, 0] + substeps * self.timestep
        control = np.ascontiguousarray(np.broadcast_to(ctrl[:, None, :], (len(ids), substeps, self.nu)))
        if env_ids is None:
            outputs = self._out.setdefault(substeps, [self._buffers(g.stop - g.start, substeps) for g in self._groups])
            for group, (out, sensors) in zip(self._groups, outputs):
                rows = slice(group.start, group.stop)
                self._rollout(group, group.stop - group.start, self.state[rows], control[rows], out, sensors)
                self.state[rows], self.sensordata[rows] = out[:, -1], sensors[:, -1]
        else:
            for group in self._groups:
                inside = (ids >= group.start) & (ids < group.stop)
                if inside.any():
                    out, sensors = self._buffers(int(inside.sum()), substeps)
                    self._rollout(group, len(out), self.state[ids[inside]], control[inside], out, sensors)
                    self.state[ids[inside]], self.sensordata[ids[inside]] = out[:, -1], sensors[:, -1]
        stepped = self.state[ids]
        return ~np.isfinite(stepped).all(axis=1) | (np.abs(stepped[:, 0] - expected_time) > 0.5 * self.timestep)

    def _buffers(self, count: int, substeps: int) -> tuple[np.ndarray, np.ndarray]:
        return np.empty((count, substeps, self.state.shape[1])), np.empty((count, substeps, self.sensordata.shape[1]))

    def _rollout(self, group: _Group, count: int, state0: np.ndarray, control: np.ndarray, out: np.ndarray,
                 sensors: np.ndarray) -> None:
        self._pool.rollout(group.models[:count], group.datas, state0, control, control_spec=_CTRL.value,
                           skip_checks=True, nstep=control.shape[1], state=out, sensordata=sensors)
