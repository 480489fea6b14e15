"""MyoDM tasks: registry, named sets and reference motions."""

from myodex.tasks.reference import ReferenceMotion
from myodex.tasks.registry import (
    ADROIT14,
    CONTROL_DT,
    MYODEX14,
    OOD43,
    PAPER57,
    TCDM26,
    TCDM40,
    Task,
    UnknownTaskError,
    all_tasks,
    get_task,
    resolve_tasks,
    task_sets,
)

__all__ = [
    "ADROIT14", "CONTROL_DT", "MYODEX14", "TCDM26", "TCDM40", "OOD43", "PAPER57", "ReferenceMotion", "Task", "UnknownTaskError",
    "all_tasks", "get_task", "resolve_tasks", "task_sets",
]
