"""`repro compare A B`: B inside A's intervals exits 0, one number outside exits 1 and names it,
bad input is one `error:` line and exit 2. Synthetic metrics.json files (tests/metrics_stub.py),
written here."""

from __future__ import annotations

import copy
import json

import pytest
from click.testing import CliRunner

from repro.cli import main
from repro.study.compare import HEADLINE_KEYS, compare, read_metrics
from tests.metrics_stub import metrics as _metrics


def _write(folder, metrics) -> str:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "metrics.json").write_text(json.dumps(metrics))
    return str(folder)


def _run(*args):
    return CliRunner().invoke(main, ["compare", *args])


def test_b_within_a_agrees_and_exits_0(tmp_path):
    a = _metrics()
    b = copy.deepcopy(a)
    b["claims"][0]["ours"] = 0.30  # moved, still inside A's [0.16, 0.34]
    b["distance_before_learning_m"]["plain"][2]["mean"] = 0.35  # n = 10: inside [0.2, 0.4]
    result = _run(_write(tmp_path / "a", a), _write(tmp_path / "b", b))
    assert result.exit_code == 0, result.output
    rows = compare(a, b).rows
    assert [r.key for r in rows] == ["fig6_distance_24", "fig7_speed_up_20", *HEADLINE_KEYS]
    assert result.output.splitlines()[-1].startswith("verdict: ")
    assert f"on all {len(rows)} numbers" in result.output


def test_a_claim_outside_exits_1_naming_it(tmp_path):
    a = _metrics()
    b = copy.deepcopy(a)
    b["claims"][1]["ours"] = 31.0  # above A's 30
    result = _run(_write(tmp_path / "a", a), _write(tmp_path / "b", b))
    assert result.exit_code == 1, result.output
    verdict = result.output.splitlines()[-1]
    assert "differs" in verdict and verdict.endswith(": fig7_speed_up_20")


def test_a_headline_outside_exits_1_naming_it(tmp_path):
    a = _metrics(claims=False)
    b = copy.deepcopy(a)
    b["updates_from_scratch"]["mean"] = 40.0  # above A's 32
    result = _run(_write(tmp_path / "a", a), _write(tmp_path / "b", b))
    assert result.exit_code == 1
    assert result.output.splitlines()[-1].endswith(": updates_from_scratch")
    # without claims only the headline quantities are compared
    assert [r.kind for r in compare(a, b).rows] == ["headline"] * len(HEADLINE_KEYS)


def test_a_claim_missing_in_b_and_a_size_not_measured_differ(tmp_path):
    a = _metrics()
    b = copy.deepcopy(a)
    del b["claims"][0]
    for curve in (
        "param_error",
        "motion_error",
        "distance_before_learning_m",
        "updates_to_threshold",
    ):
        b[curve]["plain"] = [p for p in b[curve]["plain"] if p["n"] != 24]
    c = compare(a, b)
    assert c.differing == ["fig6_distance_24", "distance_24_m"]
    notes = {r.key: r.note for r in c.rows}
    assert notes["fig6_distance_24"] == "not in B"
    assert "n = 24 in A, n = 20 in B" in notes["distance_24_m"]


def test_json_output(tmp_path):
    a = _metrics()
    result = _run(_write(tmp_path / "a", a), _write(tmp_path / "b", a), "--json")
    assert result.exit_code == 0
    doc = json.loads(result.output)
    assert doc["agrees"] is True and doc["differing"] == []
    assert len(doc["rows"]) == 2 + len(HEADLINE_KEYS)


def _bad_inputs(tmp_path):
    (tmp_path / "empty").mkdir()
    (tmp_path / "text").mkdir()
    (tmp_path / "text" / "metrics.json").write_text("not json {")
    (tmp_path / "binary").mkdir()
    (tmp_path / "binary" / "metrics.json").write_bytes(b"\xff\xfe\x00\x01")
    (tmp_path / "foreign").mkdir()
    (tmp_path / "foreign" / "metrics.json").write_text(json.dumps({"format": "other"}))
    (tmp_path / "list").mkdir()
    (tmp_path / "list" / "metrics.json").write_text("[1, 2]")
    return {
        "missing": (str(tmp_path / "nope"), "does not exist"),
        "empty": (str(tmp_path / "empty"), "holds no metrics.json"),
        "text": (str(tmp_path / "text"), "is not valid JSON"),
        "binary": (str(tmp_path / "binary"), "not text"),
        "foreign": (str(tmp_path / "foreign"), "is not a repro metrics.json"),
        "list": (str(tmp_path / "list"), "is not a repro metrics.json"),
    }


@pytest.mark.parametrize("case", ["missing", "empty", "text", "binary", "foreign", "list"])
@pytest.mark.parametrize("side", ["a", "b"])
def test_bad_input_is_one_error_line_and_exit_2(tmp_path, case, side):
    good = _write(tmp_path / "good", _metrics())
    bad, says = _bad_inputs(tmp_path)[case]
    args = (bad, good) if side == "a" else (good, bad)
    result = CliRunner().invoke(main, ["compare", *args])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and says in lines[0], lines
    with pytest.raises(ValueError, match=says):
        read_metrics(bad)


def test_a_malformed_headline_is_an_error_not_a_traceback(tmp_path):
    broken = _metrics()
    broken["updates_to_threshold"] = {"reuse": []}  # no plain curve
    result = _run(_write(tmp_path / "a", _metrics()), _write(tmp_path / "b", broken))
    assert result.exit_code == 2
    assert result.output.startswith("error: B's metrics.json has no readable headline")
