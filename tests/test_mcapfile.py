"""repro.recording.mcapfile: how both writers create a recording file."""

from __future__ import annotations

import hashlib
import os

import pytest

from repro.recording import MJCF_ATTACHMENT, RecordingExistsError, RunInfo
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
        create_mcap(path, overwrite=False, provenance={}, attachments={}, topics={}, mjcf_sha256="")


@pytest.mark.skipif(not os.path.isdir("/proc/self/fd"), reason="needs /proc/self/fd")
def test_a_failed_start_closes_the_file_again(tmp_path) -> None:
    """Schema data of the wrong type fails inside the stream, after the file was opened: the
    descriptor is closed again."""
    before = _open_descriptors()
    with pytest.raises(TypeError):
        create_mcap(
            tmp_path / "run.mcap",
            overwrite=False,
            provenance={},
            attachments={},
            topics={"/run/info": ("repro.RunInfo", "not bytes")},  # type: ignore[dict-item]
            mjcf_sha256="",
        )
    assert _open_descriptors() == before


@pytest.mark.parametrize(
    "bad, message",
    [
        ({"provenance": {"k": 1}}, "provenance must map str to str"),
        ({"attachments": {"dart.xml": "not bytes"}}, "attachments must map str to bytes"),
        ({"attachments": {MJCF_ATTACHMENT: b"<mujoco/>"}}, "does not match RunInfo.mjcf_sha256"),
    ],
)
def test_both_writers_check_what_they_write_before_creating_the_file(tmp_path, bad, message):
    """The checks are create_mcap's, so a C-REPS recording gets the same as a PoWER run's,
    and nothing is created when one fails."""
    kwargs = {"provenance": {}, "attachments": {}, **bad}
    path = tmp_path / "creps.mcap"
    with pytest.raises(ValueError, match=message):
        CrepsWriter(path, _creps_info(), **kwargs)
    assert not path.exists()
