"""Checkpoints: one zip holding the SB3 model (policy + optimizer), the observation-normalisation
statistics and a JSON header, written atomically (``myodex.rl.policy.TrainedPolicy`` acts from one).

Layout of ``iter_<N>.zip``::

    checkpoint.json       format, iteration, samples, wall time, the run's TrainConfig as a dict (and, with
                          grasp_schedule='frontier', the grasp curriculum's competence: grasp_curriculum)
    model.zip             the algorithm's ``save`` (weights, optimizer state, hyperparameters; no replay buffer)
    observation_rms.npz   running mean / var / count used to normalise observations
"""

from __future__ import annotations

import io
import json
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from myodex import __version__
from myodex.system import write_atomic

FORMAT = "myodex-checkpoint-1"


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used; the message names the file and the reason."""


@dataclass
class ObservationStats:
    mean: np.ndarray
    var: np.ndarray
    count: float
    clip: float
    enabled: bool

    def normalize(self, observation: np.ndarray) -> np.ndarray:
        if not self.enabled:
            return np.asarray(observation, dtype=np.float32)
        scaled = (observation - self.mean) / np.sqrt(self.var + 1e-8)
        return np.clip(scaled, -self.clip, self.clip).astype(np.float32)


def save_checkpoint(path: Path, model, stats: ObservationStats, header: dict[str, Any]) -> None:
    model_bytes = io.BytesIO()
    model.save(model_bytes)
    stats_bytes = io.BytesIO()
    np.savez(stats_bytes, mean=stats.mean, var=stats.var, count=stats.count, clip=stats.clip, enabled=stats.enabled)
    archive = io.BytesIO()
    with zipfile.ZipFile(archive, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("checkpoint.json", json.dumps({"format": FORMAT, **header}, indent=1))
        zf.writestr("model.zip", model_bytes.getvalue())
        zf.writestr("observation_rms.npz", stats_bytes.getvalue())
    write_atomic(Path(path), archive.getvalue())


def read_checkpoint(path: str | Path, env=None):
    """Returns ``(model, stats, header)``; any defect raises ``CheckpointError`` naming ``path``."""
    from myodex.rl.algorithms import algorithm_class

    path = Path(path)
    if not path.is_file():
        from myodex.rl.priors import shipped_policies

        hint = f" (shipped policies: {', '.join(sorted(shipped_policies()))})" if len(path.parts) == 1 else ""
        raise CheckpointError(f"{path}: no such checkpoint file{hint}")
    try:
        with zipfile.ZipFile(path) as zf:
            names = set(zf.namelist())
            missing = {"checkpoint.json", "model.zip", "observation_rms.npz"} - names
            if missing:
                raise CheckpointError(f"{path}: not a myodex checkpoint (missing {sorted(missing)})")
            header = json.loads(zf.read("checkpoint.json"))
            model_bytes = zf.read("model.zip")
            arrays = np.load(io.BytesIO(zf.read("observation_rms.npz")))
            stats = ObservationStats(
                arrays["mean"], arrays["var"], float(arrays["count"]), float(arrays["clip"]), bool(arrays["enabled"])
            )
    except CheckpointError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, KeyError, ValueError, OSError, EOFError) as error:
        raise CheckpointError(f"{path}: corrupt checkpoint ({type(error).__name__}: {error}); "
                              "delete it to resume from an earlier one") from None
    if header.get("format") != FORMAT:
        written_by = header.get("config", {}).get("myodex_version", "unknown")
        raise CheckpointError(f"{path}: format {header.get('format')!r} (written by myodex {written_by}); this "
                              f"myodex ({__version__}) reads {FORMAT!r}: install the myodex that wrote it")
    try:
        model = algorithm_class(header.get("config", {}).get("algorithm", "ppo")).load(
            io.BytesIO(model_bytes), env=env, device="cpu")
    except ValueError as error:  # SB3: observation/action spaces differ from the env's
        raise CheckpointError(f"{path}: incompatible with this environment ({error})") from None
    except Exception as error:  # noqa: BLE001 - torch/pickle raise many types for damaged payloads
        raise CheckpointError(f"{path}: model payload unreadable ({type(error).__name__}: {error})") from None
    if stats.mean.shape != model.observation_space.shape:
        raise CheckpointError(f"{path}: normalisation statistics {stats.mean.shape} do not match the policy's "
                              f"observation {model.observation_space.shape}")
    return model, stats, header
