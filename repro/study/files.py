"""The names of a study's files, and their digests: what the CLI needs to find, lock and
replace a reproduction's recordings without importing the study's jobs (and with them
scikit-learn and MuJoCo)."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = [
    "EVALUATION_FILE",
    "default_recordings_dir",
    "file_sha256",
    "is_study_output",
    "predicted_name",
    "scratch_name",
    "test_name",
    "train_name",
]

EVALUATION_FILE = "evaluation.json"


def default_recordings_dir(out_dir: str | os.PathLike) -> Path:
    """``recordings/<name of out_dir>``: where `reproduce` keeps its recordings by default."""
    return Path("recordings") / Path(out_dir).resolve().name


def train_name(seed: int, rule: str | None = None) -> str:
    """Training recording of one seed: the protocol's rule (None) or another rule's."""
    return f"train-s{seed}.mcap" if rule is None else f"train-{rule}-s{seed}.mcap"


def test_name(seed: int) -> str:
    return f"test-s{seed}.mcap"


def scratch_name(seed: int) -> str:
    return f"test-scratch-s{seed}.mcap"


def predicted_name(seed: int, n: int) -> str:
    return f"predicted-s{seed}-n{n}.mcap"


def is_study_output(name: str) -> bool:
    """Whether a file name of a recordings folder is one a study writes (and replaces)."""
    return name == EVALUATION_FILE or (
        name.endswith(".mcap") and name.startswith(("train-", "test-", "predicted-", "creps-"))
    )


def file_sha256(path: str | os.PathLike) -> str:
    """The SHA-256 of a file's bytes (evaluation.json holds one per recording)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
