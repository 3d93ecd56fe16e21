"""The paper's figures (repro.present.figures, issue 13): PNG and SVG, fig2's lines in the colour
of the
chart the classifier picks, fig3 coloured by arc length, the paper's values in the legends."""

from __future__ import annotations

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import to_rgba

from repro.present import figures


def _fig2(tmp_path, curve_labels):
    rng = np.random.default_rng(0)
    angles = rng.uniform(-0.6, 3.7, 30)
    labels = (angles > 2.2).astype(int)
    policies = rng.normal(size=(30, 37))
    ca = np.linspace(-0.6, 3.7, 200)
    cp = np.c_[np.sin(ca)[:, None] * np.ones((1, 37))]
    return figures.policy_vs_angle_figure(
        tmp_path / "fig2.png",
        solved=figures.PolicyPoints(angles, policies, labels),
        skill=figures.PolicyPoints(ca, cp, curve_labels(ca)),
        boundaries=[2.2],
        title="test",
    ), ca


def test_fig2_skill_lines_take_the_colour_of_the_classifiers_chart(tmp_path):
    def picks(a):  # chart 1 only between 2.2 and 3.0 rad, chart 0 elsewhere: three segments
        return ((a > 2.2) & (a < 3.0)).astype(int)

    fig, ca = _fig2(tmp_path, picks)
    for ax in fig.axes:
        segs = [ln for ln in ax.get_lines() if (ln.get_gid() or "").startswith("skill-chart-")]
        assert len(segs) == 3
        for ln in segs:
            chart = int(ln.get_gid().rsplit("-", 1)[1])
            x = np.asarray(ln.get_xdata())
            assert np.all(picks(x) == chart)  # every point of the segment is in that chart
            assert to_rgba(ln.get_color()) == to_rgba(figures.chart_color(chart))
        assert {to_rgba(ln.get_color()) for ln in segs} == {
            to_rgba(figures.chart_color(0)),
            to_rgba(figures.chart_color(1)),
        }
        assert any("pi/2" in t.get_text() for t in ax.texts)  # the pi/2 line is labelled
    svg = (tmp_path / "fig2.svg").read_text()
    assert 'id="skill-chart-0"' in svg and 'id="skill-chart-1"' in svg


def test_every_figure_is_written_as_png_and_svg(tmp_path):
    curves = {"skill": [{"n": n, "mean": 0.1 / n, "ci_low": -0.05, "ci_high": 0.2} for n in (2, 4)]}
    fig = figures.curve_figure(
        tmp_path / "fig7.png",
        curves,
        ylabel="updates",
        title="t",
        paper=figures.PaperMarks([(9, 4.0), (20, 2.0)], " updates", baseline=22.0),
        baseline=figures.Baseline(
            {"mean": 15.0, "ci_low": -3.0, "ci_high": 30.0}, "from scratch (ours)"
        ),
    )
    for ext in ("png", "svg"):
        assert (tmp_path / f"fig7.{ext}").stat().st_size > 5000
    assert (tmp_path / "fig7.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert (tmp_path / "fig7.svg").read_text().lstrip().startswith("<?xml")
    texts = [t.get_text() for leg in fig.legends for t in leg.get_texts()]
    assert "paper, reported in text: 4 updates at n = 9, 2 updates at n = 20" in texts
    assert "from scratch (ours), 95% interval" in texts  # the baseline's band is in the legend
    assert "from scratch, paper, reported in text: 22" in texts
    ax = fig.axes[0]
    assert ax.get_ylim()[0] == 0.0
    for coll in ax.collections:  # bands clipped at zero
        for path in coll.get_paths():
            assert path.vertices[:, 1].min() >= 0.0
    assert not ax.get_legend()  # the legend is outside the axes: it covers no line
    width, height = fig.get_size_inches() * figures.DPI
    assert width >= 1000 and height >= 600


def test_fig3_is_coloured_by_arc_length(tmp_path):
    u = np.linspace(3.0, 7.0, 12)  # all on the ceiling: one height, twelve arc lengths
    fig = figures.isomap_figure(
        tmp_path / "fig3.png",
        embedding=np.c_[u, u**2],
        arc_length=u,
        residual_variance=np.array([0.1, 0.01, 0.005]),
        intrinsic_dim=2,
    )
    colours = fig.axes[0].collections[0].get_array()
    np.testing.assert_array_equal(colours, u)
    assert (tmp_path / "fig3.svg").is_file()


def test_a_wide_baseline_interval_and_long_labels_stay_legible(tmp_path):
    curves = {"skill": [{"n": n, "mean": 3.0, "ci_low": 0.0, "ci_high": 6.0} for n in (2, 10, 30)]}
    long_label = "paper, reported in text: " + ", ".join(
        f"{v}% (a long note) at n = {v}" for v in (6, 3)
    )
    fig = figures.curve_figure(
        tmp_path / "fig.png",
        curves,
        ylabel="updates",
        title="t",
        paper=figures.PaperMarks([(6, 6.0), (15, 3.0)], label=long_label),
        baseline=figures.Baseline(
            {"mean": 25.0, "ci_low": -17.0, "ci_high": 67.0}, "from scratch (ours)"
        ),
    )
    ax = fig.axes[0]
    top = ax.get_ylim()[1]
    assert 25.0 < top < 67.0  # the limits follow the lines, not the baseline's interval
    (bar,) = [ln for ln in ax.get_lines() if ln.get_label() == "from scratch (ours), 95% interval"]
    x = np.asarray(bar.get_xdata(), dtype=float)
    assert np.all(x > 30) and np.all(x < ax.get_xlim()[1])  # right of the curves, inside
    np.testing.assert_allclose(bar.get_ydata(), [0.0, top])  # cut at the top...
    assert any(t.get_text() == "to 67" for t in ax.texts)  # ...with its real end written
    renderer = FigureCanvasAgg(fig).get_renderer()
    box = fig.legends[0].get_window_extent(renderer)
    assert box.x0 >= 0 and box.x1 <= fig.bbox.width  # the legend is not cut off
