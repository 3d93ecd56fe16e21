"""The Jinja2 environment REPORT.md's templates are rendered with, and their number filters.

The templates live in ``repro/present/templates/`` (shipped as package data): ``REPORT.md.j2``
and the sections it includes, ``macros.md.j2`` for the sentences said in several places. They
are markdown, so nothing is HTML-escaped; a name the template uses but the context lacks fails
the rendering (`jinja2.StrictUndefined`) instead of printing nothing. Block tags on a line of
their own leave no line behind (``trim_blocks``, ``lstrip_blocks``); a tag that ends a line of
text is written ``+%}`` to keep that line's newline.

Filters (each formats exactly as the f-string it replaced):

``x|f(".2f")``
    `format` (Python's format spec).
``point|ci(scale, digits, unit)``
    a curve point ``{"mean", "ci_low", "ci_high"}`` as ``"mean [low, high]"`` (`cell`).
``x|num(digits)``
    a number, or ``n/a`` for None and non-finite values (`num`).
``x|code``
    ``x`` between backticks (markdown code: a key, a setting, a file name).
``{% filter paragraph %}...{% endfilter %}``
    joins the block's lines into one markdown line, so a long sentence can be wrapped in the
    template (a line break there reads as one space).
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import jinja2

__all__ = ["TEMPLATES", "cell", "code", "num", "paragraph", "render", "seed_range"]

TEMPLATES = Path(__file__).with_name("templates")
"""The folder of the report's templates."""


def cell(p: dict | None, scale: float = 1.0, digits: int = 1, unit: str = "") -> str:
    """A curve point as ``mean [ci_low, ci_high]`` (scaled, to `digits`, `unit` after the mean);
    ``n/a`` when there is no point or no mean, the mean alone when there is no interval. An
    estimate ``{"value", "ci_low", "ci_high"}`` (metrics.json's Kaplan-Meier entries) is shown
    the same way; an upper end None beside a lower one is "unbounded"."""
    mean = None if p is None else p.get("mean", p.get("value"))
    if p is None or mean is None:
        return "n/a"
    s = f"{mean * scale:.{digits}f}{unit}"
    if p["ci_low"] is not None:
        hi = "unbounded" if p["ci_high"] is None else f"{p['ci_high'] * scale:.{digits}f}"
        s += f" [{p['ci_low'] * scale:.{digits}f}, {hi}]"
    return s


def num(x: float | None, digits: int = 1) -> str:
    """A number to `digits` decimals; ``n/a`` for None and non-finite values."""
    return "n/a" if x is None or not math.isfinite(x) else f"{x:.{digits}f}"


def seed_range(seeds) -> str:
    """Seeds as the reader reads them, in numeric order: "0-19" for a run of consecutive seeds,
    else the list ("0, 3, 10")."""
    s = sorted(int(x) for x in seeds)
    if len(s) > 2 and s == list(range(s[0], s[0] + len(s))):
        return f"{s[0]}-{s[-1]}"
    return ", ".join(str(x) for x in s)


def code(text: object) -> str:
    """`text` as markdown code: between backticks."""
    return f"`{text}`"


_BREAK = re.compile(r"\s*\n\s*")


def paragraph(text: str) -> str:
    """The text's lines joined by single spaces (the whitespace around each break becomes one
    space), without leading or trailing whitespace."""
    return _BREAK.sub(" ", text.strip())


def _environment() -> jinja2.Environment:
    env = jinja2.Environment(
        loader=jinja2.FileSystemLoader(TEMPLATES),
        autoescape=False,
        undefined=jinja2.StrictUndefined,
        keep_trailing_newline=True,
        trim_blocks=True,
        lstrip_blocks=True,
    )
    env.filters.update(
        f=format, ci=cell, num=num, paragraph=paragraph, code=code, seed_range=seed_range
    )
    return env


_ENV = _environment()


def render(template: str, **context) -> str:
    """The text of a template of ``repro/present/templates/``, filled from `context`."""
    return _ENV.get_template(template).render(**context)
