"""REPORT.md of `make reach` (`repro.study.reach`), from its metrics alone."""

from __future__ import annotations


def _rad(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def _extent(e) -> str:
    return "none" if e is None else f"{e[0]:.2f} to {e[1]:.2f} rad"


def reach_report(m: dict) -> str:
    """The report's Markdown text."""
    lines = [
        '# Two charts where reachability forces them: the "reach" variant',
        "",
        f"Domain variant `{m['variant']}`: the dart leaves the hand by {m['release_by_s']} s "
        "(dmc_dart.variants). The elbow's motor is the only one and is torque-limited, so a "
        "release deadline bounds how far round a swing the hand's velocity has turned: a g > 0 "
        "swing throws to the right early in its swing and to the left late, a g < 0 swing the "
        "mirror image.",
        "",
        "## Reachability, measured",
        "",
        "PoWER (the run's settings, capped) on a grid of targets along the surface, per family, "
        "from the family's default policy and then from its own solution of the nearest target "
        "on the other side (`repro.learning.reach`). Angles around the arm: 0 level with it on "
        "the left wall, pi/2 straight above, pi level on the right wall; the left wall ends at "
        "0.64 rad, the right wall starts at 2.50 rad.",
        "",
        "| release window | g > 0 reaches | g < 0 reaches | boundary (rad) |",
        "|---|---|---|---|",
    ]
    for name, r in m["reach_map"].items():
        lines.append(
            f"| {name} s | {_extent(r['extent_g_pos_rad'])} | {_extent(r['extent_g_neg_rad'])} "
            f"| {_rad(r['boundary_rad'])} |"
        )
    lines += [
        "",
        f"Reachability boundary of the variant: {_rad(m['reach_boundary_rad'])} rad.",
        "",
        "## The paper's protocol in the variant",
        "",
        "| seed | solved | charts | classifier switches (rad) | split - boundary (rad) | "
        "left g>0 / g<0 | right g>0 / g<0 | intrinsic dim per chart |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for seed, r in m["per_seed"].items():
        f = r["families"]
        dims = ", ".join("-" if c["intrinsic_dim"] is None else str(c["intrinsic_dim"])
                         for c in r["charts"])  # fmt: skip
        sw = ", ".join(f"{a:.2f}" for a in r["switches_rad"]) or "-"
        lines.append(
            f"| {seed} | {r['solved']} | {r['n_charts']} | {sw} | "
            f"{_rad(m['split_minus_boundary_rad'][seed])} | {f['left_g_pos']} / "
            f"{f['left_g_neg']} | {f['right_g_pos']} / {f['right_g_neg']} | {dims} |"
        )
    n = len(m["per_seed"])
    iv = m["chart_split_interval"]
    split = (
        "no seed has a classifier switch"
        if iv is None
        else f"the switch nearest the boundary lies at {iv['mean']:.2f} rad "
        f"(95% bootstrap interval {iv['low']:.2f} to {iv['high']:.2f}, {iv['n']} seeds)"
    )
    lines += [
        "",
        f"Two charts in {m['n_charts']['seeds_with_2']} of {n} seeds; {split}. The paper "
        "reports two charts split near the targets straight above the arm and intrinsic "
        "dimension 2 per chart; the targets here lie on the walls and ceiling, a 1-D task "
        "space.",
        "",
    ]
    return "\n".join(lines)
