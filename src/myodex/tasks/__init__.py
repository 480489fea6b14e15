"""MyoDM tasks: registry, named sets and reference motions."""

from myodex.tasks.reference import ReferenceMotion
from myodex.tasks.registry import (
    CONTROL_DT,
    MYODEX14,
    OOD43,
    PAPER57,
    Task,
    UnknownTaskError,
    all_tasks,
    get_task,
    resolve_tasks,
    task_sets,
)

__all__ = [
    "CONTROL_DT", "MYODEX14", "OOD43", "PAPER57", "ReferenceMotion", "Task", "UnknownTaskError",
    "all_tasks", "get_task", "resolve_tasks", "task_sets",
]
