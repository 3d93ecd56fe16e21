"""The Rerun view and `repro fit` find the same charts in a recording (repro.skill.fitting's
`solution_charts`, with the run's recorded exploration widths)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from rerun.chunk import RrdReader

from repro.cli import main
from repro.recording import read_recording
from repro.skill.analysis import solved_charts
from repro.skill.charts import analyze_charts
from repro.skill.fitting import chart_scales, recording_config

#: The exploration widths of an earlier design, which the view once scaled every run by.
STALE_WIDTHS = (0.05, 1.0, 20.0)


@pytest.fixture(scope="module")
def fitted_and_viewed(built_once):
    """A 30-task smoke run (its solutions form two charts), `repro fit` on it and `repro view`
    of it with that skill, built once for every xdist worker (read-only): (recording path, fit
    summary, view .rrd path, view output)."""

    def build(tmp: Path) -> list:
        rec, skill, rrd = tmp / "run.mcap", tmp / "skill.skops", tmp / "run.rrd"
        runner = CliRunner()
        for args in (
            ["run", "--config", "smoke", "--set", "experiment.n_tasks=30", "--out", str(rec)],
            ["fit", str(rec), "--out", str(skill)],
            ["view", str(rec), "--skill", str(skill), "--out", str(rrd), "--animate", "none"],
        ):
            result = runner.invoke(main, args)
            assert result.exit_code == 0, result.output
        summary = json.loads(skill.with_name(skill.name + ".json").read_text())
        return [str(rec), summary, str(rrd), result.output]

    rec, summary, rrd, output = built_once("view-charts", build)
    return Path(rec), summary, Path(rrd), output


def _view_charts(rrd) -> dict[int, int]:
    """Task id -> chart, read back from the view's ``manifold/task_space/tasks`` labels."""
    labels: list[str] = []
    for chunk in RrdReader(rrd).stream().to_chunks():
        if chunk.entity_path.lstrip("/") == "manifold/task_space/tasks":
            batch = chunk.to_record_batch()
            col = next(c for c in batch.column_names if c.endswith(":labels"))
            labels += [s for row in batch.column(col).to_pylist() for s in row]
    out = {}
    for text in labels:
        m = re.fullmatch(r"task (\d+), angle \S+ rad, chart (\d+)", text)
        assert m, text
        out[int(m[1])] = int(m[2])
    return out


def test_view_and_fit_find_the_same_charts(fitted_and_viewed) -> None:
    rec_path, summary, rrd, output = fitted_and_viewed
    rec = read_recording(rec_path)
    solved = [t.task_id for t in rec.tasks if t.solved]
    view = _view_charts(rrd)
    assert sorted(view) == solved  # every solved task drawn, with its chart
    n_charts = summary["n_charts"]
    assert n_charts == 2  # both throw families of this run
    assert f"{n_charts} charts" in output  # the view's own one-line summary
    assert sorted(set(view.values())) == list(range(n_charts))
    sizes = np.bincount(list(view.values()), minlength=n_charts).tolist()
    assert sizes == [c["size"] for c in summary["charts"]]
    isomap = {
        c.entity_path
        for c in RrdReader(rrd).stream().to_chunks()
        if re.fullmatch(r"/?manifold/isomap/chart_\d+", c.entity_path)
    }
    assert len(isomap) == sum(1 for c in summary["charts"] if not c["note"])
    # The same tasks in the same charts as the library's view analysis (what the view drew).
    charts = solved_charts(rec)
    assert dict(zip(solved, charts.labels.tolist(), strict=True)) == view


def test_the_stale_widths_would_have_found_other_charts(fitted_and_viewed) -> None:
    """The run's widths matter: with the old default ones this run's solutions form one
    chart, so a view that fell back to them would fail the test above."""
    rec = read_recording(fitted_and_viewed[0])
    assert chart_scales(recording_config([rec])) != STALE_WIDTHS
    finals = np.array([t.final_policy for t in rec.tasks if t.solved])
    stale = analyze_charts(finals, n_neighbors=5, group_scales=STALE_WIDTHS)
    assert stale.n_charts != fitted_and_viewed[1]["n_charts"]


def test_view_refuses_a_recording_without_widths(fitted_and_viewed) -> None:
    rec = read_recording(fitted_and_viewed[0])
    rec.run_info.config_toml = "not a config ["
    with pytest.raises(ValueError, match="exploration widths"):
        solved_charts(rec)
