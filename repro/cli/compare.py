"""`repro compare A B`: whether a reproduction (B) agrees with a reference (A).

A thin shell over `repro.study.compare`, imported inside the command so that ``repro --help``
stays instant.
"""

from __future__ import annotations

import json
import sys

import click

from repro.cli.options import json_option

__all__ = ["compare"]


@click.command()
@click.argument("reference", type=click.Path())
@click.argument("reproduction", type=click.Path())
@json_option("Print the comparison as one JSON object.")
def compare(reference, reproduction, as_json):
    """Compare two reproductions: does REPRODUCTION lie within REFERENCE's intervals?

    REFERENCE and REPRODUCTION are folders holding a metrics.json (e.g. results/paper, committed
    with the repository, and reports/paper from your own `make reproduce`). For every claim of
    the reference's metrics.json and every headline quantity it prints both values, the
    reference's 95% interval and whether the reproduction lies within, then a verdict line.
    Exit code 0 when every number agrees, 1 when one does not (the verdict names them), 2 on
    bad input (a folder without metrics.json, a file that is not one).
    """
    from repro.study.compare import compare as compare_metrics
    from repro.study.compare import comparison_text, read_metrics

    a, b = read_metrics(reference), read_metrics(reproduction)
    result = compare_metrics(a, b)
    if as_json:
        click.echo(json.dumps(result.to_json(), indent=1))
    else:
        click.echo(comparison_text(result, (reference, reproduction)))
    if not result.agrees:
        sys.exit(1)
