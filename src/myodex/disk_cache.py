"""Results of slow, deterministic searches kept on disk, so that every process does not search again.

A grasp synthesis takes 3-8 s per MyoHand task and a lift-tested Adroit grasp 10-35 s, once per process: every run of
an experiment, every resume and every evaluation searched again (the AdroitDex prior's resume: 6 min before its first
iteration). A result is stored under a key made of its arguments and a fingerprint of the code and data that make it
(every source and data file of this package, and the versions of mujoco, myosuite, gymnasium-robotics and numpy), so
any change to them is a miss, never a stale hit.

Where: ``$MYODEX_CACHE``, else ``$XDG_CACHE_HOME/myodex``, else ``~/.cache/myodex``; ``MYODEX_CACHE=off`` turns it
off. A file that cannot be read is computed again and replaced; a cache that cannot be written is skipped.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import json
import os
import tempfile
from importlib import metadata
from pathlib import Path
from typing import Callable

import numpy as np

CACHE_ENV = "MYODEX_CACHE"
PACKAGES = ("mujoco", "myosuite", "gymnasium-robotics", "numpy")  # their versions are part of every key


def cache_dir() -> Path | None:
    """The cache's directory, or None where ``MYODEX_CACHE=off``."""
    chosen = os.environ.get(CACHE_ENV)
    if chosen == "off":
        return None
    if chosen:
        return Path(chosen)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "myodex"


@functools.cache
def code_fingerprint() -> str:
    """A hash of this package's source and data files and of the versions its results depend on."""
    digest = hashlib.sha256()
    package = Path(__file__).parent
    for path in sorted(p for p in package.rglob("*") if p.suffix in (".py", ".json") and p.is_file()):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    for name in PACKAGES:
        try:
            digest.update(f"{name}=={metadata.version(name)}".encode())
        except metadata.PackageNotFoundError:
            digest.update(f"{name} absent".encode())
    return digest.hexdigest()


def cached_array(namespace: str, key: tuple, compute: Callable[[], tuple[np.ndarray, dict]]) -> tuple[np.ndarray, dict]:
    """``compute()`` (an array and a JSON-able dict of its parts) stored under ``namespace`` and ``key`` (whose
    ``repr`` must name every input that changes the result), or what an earlier process stored there."""
    directory = cache_dir()
    if directory is None:
        return compute()
    name = hashlib.sha256(repr((code_fingerprint(), key)).encode()).hexdigest()[:32]
    path = directory / namespace / f"{name}.npz"
    try:
        with np.load(path, allow_pickle=False) as stored:
            return stored["array"].copy(), json.loads(str(stored["parts"]))
    except (OSError, ValueError, KeyError):  # absent, or unreadable: computed again
        pass
    array, parts = compute()
    text = json.dumps(parts, default=_plain)
    _store(path, np.asarray(array), text)
    return array, json.loads(text)  # the same types a hit returns


def _plain(value):
    """numpy scalars and arrays as JSON's numbers and lists."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON-able")


def _store(path: Path, array: np.ndarray, parts: str) -> None:
    """Write-then-rename under a name of its own, so processes storing the same key at once do not collide."""
    tmp = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        handle, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
        with os.fdopen(handle, "wb") as file:
            np.savez(file, array=array, parts=np.array(parts))
        os.replace(tmp, path)
    except OSError:  # a read-only or full disk: the result is still returned, only not kept
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
