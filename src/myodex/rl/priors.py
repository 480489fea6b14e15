"""Policies that ship with the package, so a fresh offline install can evaluate, render and fine-tune
without training first.

Each is a myodex checkpoint in ``myodex/data/policies/`` listed in that folder's ``index.json``
(file, SHA-256, what it is); ``docs/prior.md`` is the model card. A shipped policy's name is accepted
wherever a checkpoint path is (``myodex eval duck-lift-expert``, ``myodex finetune --prior NAME``,
``myodex.load_prior(NAME)``); an existing file or directory of that name wins.
"""

from __future__ import annotations

import functools
import hashlib
import json
from pathlib import Path
from typing import Any

from myodex import __version__
from myodex.rl.checkpoint import CheckpointError

POLICY_DIR = Path(__file__).resolve().parents[1] / "data" / "policies"
INDEX_FILE = POLICY_DIR / "index.json"


@functools.cache
def shipped_policies() -> dict[str, dict[str, Any]]:
    """name -> index entry (``file``, ``sha256``, ``tasks``, ``summary``) of every shipped policy."""
    if not INDEX_FILE.is_file():
        return {}
    try:
        return json.loads(INDEX_FILE.read_text())
    except (json.JSONDecodeError, OSError) as error:
        raise CheckpointError(f"{INDEX_FILE}: unreadable index of the shipped policies of myodex {__version__} "
                              f"({error}); reinstall myodex") from None


def is_shipped_name(text: str | Path, root: str | Path | None = None) -> bool:
    """True when ``text`` names a shipped policy and no path of that name exists (relative to
    ``root``, default the current directory): then it means the shipped policy."""
    text = str(text)
    return text in shipped_policies() and not (Path(root or ".") / text).exists()


def shipped_path(name: str) -> Path:
    """The verified package file of shipped policy ``name``."""
    entries = shipped_policies()
    if name not in entries:
        raise CheckpointError(f"no shipped policy {name!r}; shipped: {sorted(entries) or 'none'} (`myodex priors`)")
    entry = entries[name]
    path = POLICY_DIR / entry["file"]
    if not path.is_file():
        raise CheckpointError(f"shipped policy {name!r}: {path} is missing from this install of myodex "
                              f"{__version__}; reinstall myodex")
    digest = hashlib.sha256(path.read_bytes()).hexdigest()
    if digest != entry["sha256"]:
        raise CheckpointError(f"shipped policy {name!r}: {path} is corrupt (SHA-256 {digest[:12]}..., "
                              f"index.json of myodex {__version__} expects {entry['sha256'][:12]}...); reinstall myodex")
    return path


def shipped_name_of(path: str | Path) -> str | None:
    """The name of the shipped policy stored at ``path`` (None: not a shipped file)."""
    path = Path(path).resolve()
    return next((name for name, entry in shipped_policies().items() if path == POLICY_DIR / entry["file"]), None)


def load_prior(name: str):
    """The shipped policy ``name`` as a ``TrainedPolicy`` (e.g. ``load_prior("duck-lift-expert")``)."""
    from myodex.rl.policy import TrainedPolicy

    return TrainedPolicy.load(shipped_path(name))
