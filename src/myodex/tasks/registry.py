"""Every MyoDM task whose reference motion ships with myosuite, and the named task sets of the paper.

A task is ``<object>-<motion>`` (``airplane-fly1``), named after its reference file
``MyoHand_<object>_<motion>.npz``. Its object is taken from that file name, which also fixes
myosuite's ``MyoHandPiggybankPass-v0`` (registered with the wineglass).
"""

from __future__ import annotations

import difflib
import functools
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from myodex import assets
from myodex.tasks.reference import ReferenceMotion

CONTROL_DT = 0.02  # s per environment step: 10 MuJoCo substeps of 2 ms

# The paper's appendix table, in its row order; the first 14 rows are the MyoDex pre-training tasks.
PAPER57 = (
    "stamp-stamp1", "banana-pass1", "cup-drink1", "mug-drink3", "alarmclock-see1", "train-play1",
    "scissors-use1", "wineglass-drink2", "hammer-use1", "wineglass-toast1", "cup-pour1",
    "waterbottle-shake1", "airplane-fly1", "airplane-pass1",
    "mouse-lift", "apple-lift", "spheresmall-lift", "torusmedium-lift", "airplane-lift", "elephant-lift",
    "alarmclock-lift", "spheremedium-lift", "toothpaste-lift", "flashlight-lift", "stapler-staple2",
    "duck-lift", "wineglass-lift", "watch-lift", "phone-lift", "stapler-staple1", "cylindermedium-lift",
    "torussmall-lift", "stamp-lift", "toruslarge-lift", "cup-pass1", "toothpaste-squeeze1", "stapler-lift",
    "watch-pass1", "cylindersmall-pass1", "flashlight-on2", "toruslarge-inspect1", "stanfordbunny-inspect1",
    "elephant-pass1", "duck-inspect1", "cylindersmall-inspect1", "flashlight-on1", "spheresmall-pass1",
    "apple-pass1", "toothbrush-brush1", "bowl-drink2", "spheresmall-inspect1", "mug-lift",
    "cubesmall-pass1", "bowl-pass1", "teapot-pour2", "torussmall-pass1", "pyramidsmall-inspect1",
)
MYODEX14 = PAPER57[:14]
OOD43 = PAPER57[14:]

# TCDM's Adroit object-mimic tasks (tcdm/envs/assets/task_trajs.yaml, "obj_mimic", without the D'Hand,
# D'Manus and relocate entries; door-open and hammer-strike are not MyoDM tasks). All 40 ship as MyoDM
# references. AdroitDex pre-trains on the paper's 14 and is evaluated on the rest of TCDM's.
TCDM40 = (
    "headphones-pass1", "elephant-pass1", "eyeglasses-pass1", "flute-pass1", "banana-pass1", "hand-inspect1",
    "binoculars-pass1", "stanfordbunny-inspect1", "toruslarge-inspect1", "alarmclock-see1", "fryingpan-cook2",
    "airplane-fly1", "cup-drink1", "scissors-use1", "cup-pour1", "mug-drink3", "waterbottle-shake1",
    "flashlight-on2", "wineglass-toast1", "piggybank-use1", "wineglass-drink2", "lightbulb-pass1",
    "wineglass-drink1", "mouse-use1", "knife-chop1", "airplane-pass1", "duck-inspect1", "hammer-use1",
    "stamp-stamp1", "train-play1", "toothpaste-lift", "watch-lift", "toothbrush-lift", "stapler-lift",
    "mouse-lift", "waterbottle-lift", "spheremedium-lift", "alarmclock-lift", "flashlight-lift", "duck-lift",
)
ADROIT14 = MYODEX14  # the paper: "the same 14 tasks that we used for training MyoDex"
TCDM26 = tuple(name for name in TCDM40 if name not in ADROIT14)  # unseen by AdroitDex (the paper evaluates 34)


class UnknownTaskError(ValueError):
    """A task or task-set name that does not exist; the message lists the closest names."""


@dataclass(frozen=True)
class Task:
    name: str
    object: str
    motion: str

    @property
    def reference(self) -> ReferenceMotion:
        return _load_reference(self.object, self.motion)

    @property
    def horizon(self) -> int:
        """Policy steps per episode: one per reference frame after the first (the whole motion)."""
        return len(self.reference.times) - 1

    @property
    def duration(self) -> float:
        return self.reference.duration

    @property
    def spread(self) -> tuple[float, float]:
        return self.reference.displacement_spread()


@functools.cache
def _load_reference(object_name: str, motion: str) -> ReferenceMotion:
    return ReferenceMotion.load(assets.reference_path(object_name, motion))


@functools.cache
def all_tasks() -> dict[str, Task]:
    tasks = {}
    for path in sorted(assets.reference_dir().glob("MyoHand_*_*.npz")):
        object_name, motion = path.stem[len("MyoHand_"):].rsplit("_", 1)
        name = f"{object_name}-{motion}"
        tasks[name] = Task(name=name, object=object_name, motion=motion)
    return tasks


def get_task(name: str) -> Task:
    tasks = all_tasks()
    if name not in tasks:
        raise UnknownTaskError(_unknown_message("task", name, list(tasks) + list(task_sets())))
    return tasks[name]


def _normalised_spreads(names: Sequence[str]) -> np.ndarray:
    """(len(names), 2) spreads, each axis divided by its maximum over the paper's 57 tasks."""
    scale = np.array([get_task(n).spread for n in PAPER57]).max(axis=0)
    return np.array([get_task(n).spread for n in names]) / scale


def farthest_point_order(names: Sequence[str], seed: Sequence[str], count: int) -> list[str]:
    """Greedily add from ``names`` the task farthest (in normalised spread) from those chosen so far.

    Starts from ``seed`` (or, when empty, from the task with the largest spread); ties break by order.
    """
    chosen = list(seed)
    pool = [n for n in names if n not in chosen]
    points = dict(zip(pool, _normalised_spreads(pool)))
    if not chosen:
        first = max(pool, key=lambda n: float(np.linalg.norm(points[n])))
        chosen.append(first)
        pool.remove(first)
    chosen_points = list(_normalised_spreads(chosen))
    added: list[str] = [] if seed else chosen[:]
    while len(added) < count and pool:
        distance = {n: min(np.linalg.norm(points[n] - c) for c in chosen_points) for n in pool}
        best = max(pool, key=lambda n: distance[n])
        pool.remove(best)
        added.append(best)
        chosen_points.append(points[best])
    return added


def nearest_match(targets: Sequence[str], candidates: Sequence[str]) -> list[str]:
    """For each target in order, the closest unused candidate in normalised spread."""
    pool = list(candidates)
    points = dict(zip(pool, _normalised_spreads(pool)))
    matched = []
    for target, point in zip(targets, _normalised_spreads(targets)):
        best = min(pool, key=lambda n: float(np.linalg.norm(points[n] - point)))
        pool.remove(best)
        matched.append(best)
    return matched


@functools.cache
def task_sets() -> dict[str, tuple[str, ...]]:
    """Named task sets. The ablation sets are derived from the displacement spreads (docs/tasks.md)."""
    myodex6 = tuple(farthest_point_order(MYODEX14, seed=(), count=6))
    myodex18 = MYODEX14 + tuple(farthest_point_order(OOD43, seed=MYODEX14, count=4))
    ood_by_spread = sorted(OOD43, key=lambda n: (float(_normalised_spreads([n]).sum()), OOD43.index(n)))
    return {
        "paper57": PAPER57,
        "myodex14": MYODEX14,
        "ood43": OOD43,
        "adroit14": ADROIT14,
        "tcdm40": TCDM40,
        "tcdm26": TCDM26,
        "all": tuple(all_tasks()),
        "myodex6": myodex6,
        "myodex18": myodex18,
        "heldout39": tuple(n for n in PAPER57 if n not in myodex18),
        "alt-diverse14": tuple(nearest_match(MYODEX14, OOD43)),
        "alt-homogeneous14": tuple(ood_by_spread[:14]),
    }


def _unknown_message(kind: str, name: str, known: Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(known), n=5, cutoff=0.5)
    hint = f" Closest: {', '.join(close)}." if close else ""
    return f"unknown {kind} '{name}'.{hint} Run `myodex tasks` for the full list."


def resolve_tasks(spec: str | Sequence[str]) -> list[Task]:
    """Tasks named by a task name, a set name, a comma-separated list of either, or a list of them.

    Duplicates are dropped, first occurrence kept.
    """
    items = spec.split(",") if isinstance(spec, str) else list(spec)
    items = [item.strip() for item in items if item.strip()]
    if not items:
        raise UnknownTaskError("no task given. Name a task, a set (e.g. myodex14) or a comma list.")
    sets = task_sets()
    names: list[str] = []
    for item in items:
        if item in sets:
            names.extend(sets[item])
        elif item in all_tasks():
            names.append(item)
        else:
            raise UnknownTaskError(_unknown_message("task or set", item, list(all_tasks()) + list(sets)))
    return [get_task(n) for n in dict.fromkeys(names)]
