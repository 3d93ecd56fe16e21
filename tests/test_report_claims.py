"""REPORT.md of a small study says exactly the claims table's verdicts: the table's rows match
metrics.json's ``claims``, the summary lists each claim under its own verdict, and no sentence
judges a number against the paper by its mean alone."""

from __future__ import annotations

import json
import re

import pytest

VERDICT_WORDS = {"consistent": "Consistent:", "differs": "Differs:", "undecided": "Undecided:"}


@pytest.fixture(scope="module")
def study(smoke_study):
    """The shared smoke study's metrics.json and REPORT.md (read-only)."""
    out = smoke_study["out"]
    return json.loads((out / "metrics.json").read_text()), (out / "REPORT.md").read_text()


def _table_rows(text: str) -> list[list[str]]:
    section = text.split("## Claims", 1)[1].split("\n## ", 1)[0]
    rows = [line for line in section.splitlines() if line.startswith("| ")]
    return [[c.strip() for c in r.strip("|").split(" | ")] for r in rows[1:]]  # no header


def _summary(text: str) -> str:
    return next(line for line in text.splitlines() if line.startswith("- **In short**"))


def test_the_report_opens_with_the_claims_table(study):
    metrics, text = study
    first = text.index("## ")
    assert text[first:].startswith("## Claims")
    assert text.index("## Claims") < text.index("## Figures") < text.index("## Diagnostics")
    assert "## How the numbers are computed" in text
    assert metrics["interval_method"] in text


def test_the_table_says_the_claims_verdicts(study):
    metrics, text = study
    rows = _table_rows(text)
    claims = metrics["claims"]
    assert len(rows) == len(claims) > 10
    for row, claim in zip(rows, claims, strict=True):
        assert row[-1] == f"**{claim['verdict']}**", (row, claim["id"])
    for c in claims:
        assert set(c) >= {"id", "paper", "ours", "ci_low", "ci_high", "margin", "verdict"}


def test_no_sentence_contradicts_the_table(study):
    metrics, text = study
    rows = _table_rows(text)
    summary = _summary(text)
    parts = re.split(r"(Consistent:|Differs:|Undecided:)", summary)
    said = {parts[i]: parts[i + 1] for i in range(1, len(parts) - 1, 2)}
    for row, claim in zip(rows, metrics["claims"], strict=True):
        label = row[0]
        for verdict, word in VERDICT_WORDS.items():
            assert (label in said[word]) == (claim["verdict"] == verdict), (label, verdict)
    # no verdict from a mean alone, and no word about how the project was developed
    for stale in ("close to the paper's", " meets the ", " misses the ", "issue"):
        assert stale not in text, stale
    assert "ABLATION.md](" not in text  # no ablation beside this report: no link to it
