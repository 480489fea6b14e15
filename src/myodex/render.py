"""Offscreen video of an episode with the target drawn as a translucent ghost of the object.

Uses MuJoCo's renderer; on a machine without a display set ``MUJOCO_GL=osmesa`` (CPU) or
``MUJOCO_GL=egl`` (GPU) before mujoco is imported (the CLI defaults to osmesa).
"""

from __future__ import annotations

import copy
from pathlib import Path

import mujoco
import numpy as np

from myodex import physics, rotations
from myodex.robots import get_robot
from myodex.env.grasp_synthesis import DIGITS
from myodex.env.rollout import rollout
from myodex.tasks import CONTROL_DT, Task

GHOST_RGBA = np.array([0.2, 0.9, 0.3, 0.35], dtype=np.float32)


class EpisodeRenderer:
    def __init__(self, task: Task, physics_config: physics.PhysicsConfig, width: int = 480, height: int = 360,
                 robot: str = "myohand"):
        self.task = task
        self.model = copy.copy(physics.load_model(task.object, physics_config, robot))  # private copy: visual tweaks only
        if robot == "myohand":
            self.model.geom_rgba[self.model.geom("body").id, 3] = 0.0  # hide the torso mesh, as myosuite does
        self.model.vis.global_.offwidth = max(self.model.vis.global_.offwidth, width)
        self.model.vis.global_.offheight = max(self.model.vis.global_.offheight, height)
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, height=height, width=width)
        body = self.model.body(task.object).id
        self._rest = self.model.body_pos[body].copy()
        self._visual = self.model.geom(f"{task.object}_visual").id
        self.options = mujoco.MjvOption()
        self.options.sitegroup[:] = 0  # the scene's own target site is replaced by the ghost
        for flag in (mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            self.renderer.scene.flags[flag] = 0  # software GL: several times faster without them
        if robot == "myohand":  # the 39 muscle paths hide the fingers and the object
            self.options.flags[mujoco.mjtVisFlag.mjVIS_TENDON] = 0
        self._wrist = self.model.body(get_robot(robot).wrist_body).id
        self._forearm = self.model.body_parentid[self._wrist]
        self.camera = mujoco.MjvCamera()
        self._framed = False

    def _frame_camera(self) -> None:
        """Look at the box around the object's reference path and the wrist, from the side of the
        forearm and a little in front of it, close enough that both fill the picture."""
        path = self.task.reference.object_pos + self._rest
        points = np.vstack([path, self.data.xpos[self._wrist]])
        self.camera.lookat[:] = (points.min(axis=0) + points.max(axis=0)) / 2
        self.camera.distance = 0.35 + 1.5 * float(np.ptp(points, axis=0).max())
        forearm = self.data.xpos[self._wrist] - self.data.xpos[self._forearm]
        self.camera.azimuth = float(np.degrees(np.arctan2(forearm[1], forearm[0]))) - 30.0
        self.camera.elevation = -25.0
        self._framed = True

    def frame(self, qpos: np.ndarray, target_pos: np.ndarray, target_quat: np.ndarray) -> np.ndarray:
        self.data.qpos[:] = qpos
        mujoco.mj_forward(self.model, self.data)
        if not self._framed:  # framed on the episode's first state (the pre-grasp)
            self._frame_camera()
        self.renderer.update_scene(self.data, self.camera, self.options)
        scene = self.renderer.scene
        if scene.ngeom < scene.maxgeom:
            body_rot = rotations.to_matrix(target_quat)
            geom_rot = body_rot @ rotations.to_matrix(self.model.geom_quat[self._visual])
            pos = target_pos + self._rest + body_rot @ self.model.geom_pos[self._visual]
            ghost = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(ghost, mujoco.mjtGeom.mjGEOM_MESH, np.zeros(3), pos, geom_rot.flatten(), GHOST_RGBA)
            ghost.dataid = 2 * self.model.geom_dataid[self._visual]  # scene meshes: 2 id (2 id + 1: convex hull)
            scene.ngeom += 1
        return self.renderer.render().copy()

    def close(self) -> None:
        self.renderer.close()


def record_episode(batch, step, renderer: EpisodeRenderer | None = None
                   ) -> tuple[dict, list[np.ndarray], list[dict]]:
    """Run environment 0 of ``batch`` for one episode, ``step(observation) -> StepResult`` advancing
    it; returns the episode's metrics, with a renderer one frame per step (target as a ghost), and the
    per-step trace (``trace_row``): where along the reference the episode scored and where it did not, and
    from the first step the object is ``reward.lift_height`` up, how far it has turned in the hand since
    (``in_hand_rotation_deg``, blank before), and which digits touch it (``digits_on_object``, e.g.
    ``thumb+index``: whether the hand holds the object or pushes it)."""
    frames: list[np.ndarray] = []
    trace: list[dict] = []
    lifted_in_hand = None  # the object's orientation in the hand when it was first lifted

    def snapshot():
        if renderer is not None:
            target_pos, target_quat = batch.target_pose(batch.step_count)
            frames.append(renderer.frame(batch.backend.qpos[0], target_pos[0], target_quat[0]))

    snapshot()
    for done in rollout(batch, step):
        row = trace_row(int(batch.step_count[0]), done.result, batch.config.success_distance)
        in_hand = batch.object_in_hand()[:1]
        if lifted_in_hand is None and done.result.object_height[0] >= batch.config.reward.lift_height:
            lifted_in_hand = in_hand
        row["in_hand_rotation_deg"] = ("" if lifted_in_hand is None else
                                       round(float(np.degrees(rotations.angle_between(in_hand, lifted_in_hand)[0])), 2))
        row["digits_on_object"] = "+".join(d for d, on in zip(DIGITS, batch.digits_touching()[0]) if on)
        trace.append(row)
        snapshot()
        if 0 in done.ended:  # the batch is reset only when the next step is asked for
            break
    return batch.episode_metrics(0), frames, trace


def trace_row(step: int, result, success_distance: float) -> dict:
    """Environment 0's tracking after one step, in the units of the paper's tables (mm, degrees, cm)."""
    return {"step": step, "position_error_mm": round(1000 * float(result.position_error[0]), 2),
            "orientation_error_deg": round(float(np.degrees(result.orientation_error[0])), 2),
            "object_height_cm": round(100 * float(result.object_height[0]), 2),
            "target_height_cm": round(100 * float(result.target_height[0]), 2),
            "on_table": bool(result.on_table[0]), "within": bool(result.position_error[0] < success_distance)}


def missed_steps(trace: list[dict]) -> list[tuple[int, int]]:
    """The runs of consecutive steps outside the success distance, as (first, last) step pairs."""
    runs: list[tuple[int, int]] = []
    for row in trace:
        if row["within"]:
            continue
        if runs and runs[-1][1] == row["step"] - 1:
            runs[-1] = (runs[-1][0], row["step"])
        else:
            runs.append((row["step"], row["step"]))
    return runs


def write_trace(trace: list[dict], path: str | Path) -> Path:
    import csv

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(trace[0]))
        writer.writeheader()
        writer.writerows(trace)
    return path


def write_video(frames: list[np.ndarray], path: str | Path, fps: int = round(1 / CONTROL_DT)) -> Path:
    import imageio.v2 as imageio

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    imageio.mimwrite(path, frames, fps=fps, macro_block_size=1)
    return path
