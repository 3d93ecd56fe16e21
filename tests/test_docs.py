"""The generated documentation (docs/CLI.md, docs/CONFIG.md, README's generated blocks) equals
what its generators write, and `python -m repro.cli.docs --check` (make check-docs) catches a
hand edit, names the stale file and says how to rewrite it."""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from repro.cli import main as repro_main
from repro.cli.docs import BLOCKS, FILES, cli_markdown, replace_block
from repro.cli.docs import main as docs_main
from repro.core.config import RunConfig
from repro.present.docs import config_markdown, key_range, results_markdown
from tests.metrics_stub import metrics as _metrics

ROOT = Path(__file__).resolve().parents[1]


def _copy(tmp_path: Path, metrics: dict | None) -> Path:
    """A repository root with this README and docs/, and a synthetic results/paper."""
    root = tmp_path / "repo"
    (root / "docs").mkdir(parents=True)
    shutil.copy(ROOT / "README.md", root / "README.md")
    for name in FILES:
        shutil.copy(ROOT / name, root / name)
    if metrics is not None:
        (root / "results/paper").mkdir(parents=True)
        (root / "results/paper/metrics.json").write_text(json.dumps(metrics))
    return root


def _docs(root: Path, *args: str):
    return CliRunner().invoke(docs_main, [*args, "--root", str(root)])


def test_committed_cli_and_config_docs_are_fresh():
    for name, generate in FILES.items():
        assert (ROOT / name).read_text() == generate(ROOT), f"{name} is stale: make results"


def test_committed_readme_blocks_are_fresh():
    if not (ROOT / "results/paper/metrics.json").is_file():
        pytest.skip("results/paper/metrics.json is not there yet (make results writes it)")
    text = (ROOT / "README.md").read_text()
    for name, generate in BLOCKS.items():
        assert replace_block(text, name, generate(ROOT)) == text, f"README.md:{name} is stale"


def test_check_passes_after_write_and_fails_on_a_hand_edit(tmp_path):
    root = _copy(tmp_path, _metrics())
    assert _docs(root, "--write").exit_code == 0
    result = _docs(root, "--check")
    assert result.exit_code == 0, result.output
    readme = (root / "README.md").read_text()
    begin = readme.index("<!-- generated:results:begin -->")
    row = readme.index("| updates from scratch |", begin)
    edited = readme[:row] + readme[row:].replace("22.0 [12.0, 32.0]", "22.0 [12.0, 33.0]", 1)
    assert edited != readme
    (root / "README.md").write_text(edited)
    result = _docs(root, "--check")
    assert result.exit_code == 1
    assert "stale: README.md" in result.output and "--write" in result.output
    assert "33.0" in result.output  # the diff shows the edited line
    assert _docs(root, "--write").exit_code == 0
    assert (root / "README.md").read_text() == readme


@pytest.mark.parametrize("name", list(FILES))
def test_check_names_an_edited_generated_file(tmp_path, name):
    root = _copy(tmp_path, _metrics())
    _docs(root, "--write")
    path = root / name
    path.write_text(path.read_text().replace("|", "¦", 1))
    result = _docs(root, "--check")
    assert result.exit_code == 1
    assert f"stale: {name}" in result.output
    assert result.output.strip().splitlines()[-1].startswith("error: stale generated docs: ")


def test_check_without_results_is_one_error_line(tmp_path):
    root = _copy(tmp_path, None)
    env = {**os.environ, "PYTHONPATH": str(ROOT), "MUJOCO_GL": "disable"}
    done = subprocess.run(
        [sys.executable, "-m", "repro.cli.docs", "--check", "--root", str(root)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: results/paper/metrics.json is missing")
    assert "make results" in lines[0]


def test_readme_without_a_block_is_an_error(tmp_path):
    root = _copy(tmp_path, _metrics())
    text = (root / "README.md").read_text().replace("<!-- generated:results:end -->", "")
    (root / "README.md").write_text(text)
    result = _docs(root, "--check")
    assert result.exit_code == 2
    assert "README.md has no block <!-- generated:results:begin -->" in result.output


def test_make_help_lists_every_declared_target_with_what_it_does():
    """README points to `make help` instead of a table: it names every .PHONY target of the
    Makefile, each with its line, so a target added without its `## name: what` comment fails."""
    makefile = (ROOT / "Makefile").read_text()
    phony = re.search(r"^\.PHONY:(.*)$", makefile, flags=re.M).group(1).split()
    done = subprocess.run(
        ["make", "-s", "--no-print-directory", "help"],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    rows = [line.split(maxsplit=2) for line in done.stdout.splitlines()]
    assert all(len(row) == 3 and row[0] == "make" for row in rows), done.stdout
    assert sorted(row[1] for row in rows) == sorted(phony)


def test_cli_doc_holds_every_command_s_help():
    text = cli_markdown()
    for name, command in repro_main.commands.items():
        assert f"## repro {name}\n" in text
        assert f"Usage: repro {name} [OPTIONS]" in text
        for param in command.params:
            for opt in getattr(param, "opts", []):
                if opt.startswith("--"):
                    assert opt in text, (name, opt)


def test_config_doc_holds_every_key_with_its_enforced_range():
    text = config_markdown()
    defaults = RunConfig()
    for section in ("experiment", "power", "policy", "skill", "recording", "reproduce"):
        for key, value in vars(getattr(defaults, section)).items():
            assert f"| `{section}.{key}` |" in text
            assert key_range(section, key, value)
    assert key_range("experiment", "n_tasks", 60) == "in [1, 10000]"
    assert key_range("power", "sigma_g", 0.35) == "in [0, 10] rad"
    assert key_range("power", "update", "feature") == "one of feature, feature_full, identity"
    assert key_range("recording", "trajectories", True) == "true or false"


def test_results_table_shows_the_metrics_and_the_claims():
    m = _metrics()
    text = results_markdown(m, {"commit": "0123456789abcdef", "command": "make reproduce"})
    assert "| updates from scratch | 22.0 | 22.0 [12.0, 32.0] |  |" in text
    assert "| distance before learning, n = 24 (cm) | 30 | 30 [20, 40] | 24 |" in text
    consistent = [c["id"] for c in m["claims"] if c["verdict"] == "consistent"]
    line = next(ln for ln in text.splitlines() if ln.startswith("- **consistent**"))
    assert f"({len(consistent)})" in line and all(f"`{i}`" in line for i in consistent)
    assert "`fig6_distance_24`" in line
    assert "3 seeds" in text and "`0123456789ab`" in text and "`make reproduce`" in text
    # a report redrawn from the recordings: metrics.json is still the run's, and says so
    redrawn = {"commit": "fedcba9876543210", "command": "repro report recordings/paper"}
    redrawn["recordings"] = {"commit": "0123456789abcdef", "command": "make reproduce"}
    text = results_markdown(m, redrawn)
    assert "`0123456789ab`, `make reproduce`" in text and "fedcba" not in text
    del m["claims"]
    assert "Verdicts of the" not in results_markdown(m)


def test_results_table_names_both_reuse_sources_with_the_papers_sentence():
    from repro.study.paper import REUSE_QUOTES

    def curve(mean):
        return [{"n": 9, "mean": mean, "ci_low": mean / 2, "ci_high": 2 * mean}]

    m = {**_metrics(), "methods": {}}
    assert "reuse of PoWER" not in results_markdown(m)
    m["methods"] = {
        name: {"distance_before_learning_m": curve(d), "updates_to_threshold": curve(u)}
        for name, d, u in (("paper_reuse", 0.4, 1.5), ("paper_hindsight", 0.2, 0.75))
    }
    text = results_markdown(m)
    for name, (dist, upd) in (
        ("paper_reuse", ("40 [20, 80] (n = 9)", "1.5 [0.8, 3.0] (n = 9)")),
        ("paper_hindsight", ("20 [10, 40] (n = 9)", "0.8 [0.4, 1.5] (n = 9)")),
    ):
        assert f'| `{name}`: "...{REUSE_QUOTES[name]}..." | {dist} | {upd} |' in text


def test_every_relative_link_of_the_committed_markdown_resolves():
    """README, docs/ and the committed reports link to each other and to their figures: every
    relative link points to a file of the checkout (results/paper's report links to the reach
    report, so results/ holds it too)."""
    pages = [
        ROOT / "README.md",
        *sorted(ROOT.glob("docs/*.md")),
        *sorted(ROOT.glob("results/*/*.md")),
    ]
    link = re.compile(r"\]\(([^)\s]+)\)")
    broken = []
    for page in pages:
        for match in link.finditer(page.read_text()):
            target = match.group(1).split("#")[0]
            if target and "://" not in target and not (page.parent / target).exists():
                broken.append(f"{page.relative_to(ROOT)} -> {target}")
    assert len(pages) > 5 and broken == [], broken
