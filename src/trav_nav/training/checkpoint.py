"""Atomic, resumable training checkpoints: ``<dir>/last.pt`` after every epoch, ``<dir>/best.pt``
whenever the held-out loss improves.

A checkpoint is a plain dict of tensors and numbers (loadable with ``weights_only=True``):
``{"model": state_dict, "optimizer": state_dict, "epoch": int (completed epochs),
"best_loss": float, "best_epoch": int, "history": {name: [float, ...]}, "net_config": dict}``.
Random state is not stored: every epoch seeds its own generator from (seed, epoch), so a
resumed run draws the same crops as an uninterrupted one.
"""

from pathlib import Path
from typing import Any, Dict, Optional

import torch

from ..base.io_utils import PathLike, atomic_path


class CheckpointError(RuntimeError):
    """A checkpoint is missing, unreadable or does not fit the model."""


def save_checkpoint(path: PathLike, state: Dict[str, Any]) -> None:
    """Write ``state`` to ``path`` atomically (temporary file + rename)."""
    with atomic_path(path) as tmp:
        torch.save(state, str(tmp))


def load_checkpoint(path: PathLike, map_location: Any = "cpu") -> Dict[str, Any]:
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        return torch.load(str(path), map_location=map_location, weights_only=True)
    except Exception as exc:  # torch raises several types for corrupt files
        raise CheckpointError(f"{path}: unreadable checkpoint ({type(exc).__name__}: {exc})") from None


def latest_checkpoint(directory: PathLike) -> Optional[Path]:
    """``<directory>/last.pt`` if it exists."""
    p = Path(directory) / "last.pt"
    return p if p.is_file() else None
