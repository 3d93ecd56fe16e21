"""repro.recording.mcapfile: how both writers create a recording file."""

from __future__ import annotations

import hashlib
import os

import pytest

from repro.recording import RecordingExistsError, RunInfo
from repro.recording.creps import CrepsWriter
from repro.recording.mcapfile import create_mcap


def _creps_info() -> RunInfo:
    return RunInfo(
        config_toml="",
        root_seed=0,
        task_seeds=[],
        versions={},
        n_tasks=0,
        mjcf_sha256=hashlib.sha256(b"").hexdigest(),
    )


def _open_descriptors() -> int:
    return len(os.listdir("/proc/self/fd"))


def test_a_creps_recording_is_never_replaced_unless_asked(tmp_path) -> None:
    path = tmp_path / "creps.mcap"
    path.write_bytes(b"an earlier run")
    with pytest.raises(RecordingExistsError, match="already exists"):
        CrepsWriter(path, _creps_info(), provenance={}, attachments={})
    assert path.read_bytes() == b"an earlier run"
    with CrepsWriter(path, _creps_info(), provenance={}, attachments={}, overwrite=True):
        pass
    assert path.read_bytes() != b"an earlier run"


def test_an_unwritable_place_is_one_value_error_naming_it(tmp_path) -> None:
    path = tmp_path / "missing" / "run.mcap"
    with pytest.raises(ValueError, match=f"cannot create {path}"):
        create_mcap(path, overwrite=False, provenance={}, attachments={}, topics={})


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc/self/fd")
def test_a_failed_start_closes_the_file_again(tmp_path) -> None:
    """A bad attachment fails after the file was opened: the descriptor is closed again."""
    before = _open_descriptors()
    with pytest.raises(TypeError):
        create_mcap(
            tmp_path / "run.mcap",
            overwrite=False,
            provenance={},
            attachments={"mjcf.xml": "not bytes"},  # type: ignore[dict-item]
            topics={},
        )
    assert _open_descriptors() == before
