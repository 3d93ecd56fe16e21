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
        "| release window | g > 0 reaches | g < 0 reaches | boundary (rad) | grid targets "
        "reached by neither |",
        "|---|---|---|---|---|",
    ]
    for name, r in m["reach_map"].items():
        window = "none (the paper's domain)" if name == "none" else f"{name} s"
        neither = sum(not (t["g_pos"] or t["g_neg"]) for t in r["targets"])
        lines.append(
            f"| {window} | {_extent(r['extent_g_pos_rad'])} | {_extent(r['extent_g_neg_rad'])} "
            f"| {_rad(r['boundary_rad'])} | {neither} of {len(r['targets'])} |"
        )
    b = m["reach_boundary_rad"]
    lines += [
        "",
        f"Reachability boundary of the variant: {_rad(b)} rad (the middle of the angles both "
        "families reach).",
        "",
    ]
    for name, p in m["protocols"].items():
        lines += _protocol_section(name, p, m["n_tasks"], surface=name.startswith("surface"))
    lines += _verdicts(m)
    return "\n".join(lines)


def _interval(iv, fmt: str = ".2f") -> str:
    if iv is None:
        return "-"
    return f"{iv['mean']:{fmt}} [{iv['low']:{fmt}}, {iv['high']:{fmt}}] ({iv['n']} seeds)"


def _protocol_section(name: str, p: dict, n_tasks: int, surface: bool) -> list[str]:
    lines = [
        f"## `{name}`: {p['description']}",
        "",
        "| seed | solved | charts | classifier switches (rad) | split - boundary (rad) | "
        "left g>0 / g<0 | right g>0 / g<0 | per chart: left/right, g>0/g<0, intrinsic dim |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for seed, r in p["per_seed"].items():
        f = r["families"]
        charts = "; ".join(
            f"{c['left']}L/{c['right']}R, {c['g_pos']}+/{c['g_neg']}-, "
            f"d={'-' if c['intrinsic_dim'] is None else c['intrinsic_dim']}"
            for c in r["charts"]
        )
        sw = ", ".join(f"{a:.2f}" for a in r["switches_rad"]) or "-"
        lines.append(
            f"| {seed} | {r['solved']}/{r['tasks']} | {r['n_charts']} | "
            f"{sw if surface else 'n/a'} | {_rad(p['split_minus_boundary_rad'][seed])} | "
            f"{f['left_g_pos']} / {f['left_g_neg']} | {f['right_g_pos']} / {f['right_g_neg']} "
            f"| {charts} |"
        )
    n = len(p["per_seed"])
    dims = ", ".join(f"{k}: {v}" for k, v in p["intrinsic_dim_counts"].items()) or "none"
    lines += [
        "",
        f"Solved tasks: {_interval(p['solved_interval'], '.1f')} of {n_tasks}. Charts: "
        f"{_interval(p['n_charts']['interval'])}; two charts in "
        f"{p['n_charts']['seeds_with_2']} of {n} seeds.",
    ]
    if surface:
        lines[-1] += (
            f" The classifier's switch nearest the reachability boundary: "
            f"{_interval(p['chart_split_interval'])} rad; within 0.2 rad of the boundary in "
            f"{p['seeds_split_within_0.2_rad']} of {n} seeds. Where the families split (g < 0 "
            f"before, g > 0 after, whatever the charts; seeds with both families): "
            f"{_interval(p['family_split_interval'])} rad; within 0.2 rad of the boundary in "
            f"{p['seeds_family_split_within_0.2_rad']} of {n} seeds."
        )
    lines[-1] += (
        f" Intrinsic dimension (mean over a seed's charts): "
        f"{_interval(p['intrinsic_dim_interval'])}; charts per dimension: {dims}."
    )
    return [*lines, ""]


def _most_common(counts: dict[str, int]) -> int | None:
    return int(max(counts, key=lambda k: counts[k])) if counts else None


def _sides(p: dict) -> tuple[int, int, int]:
    """(solutions whose family is its side's: g < 0 left, g > 0 right; g < 0 anywhere; all)."""
    fams = p["families"].values()
    own = sum(f["left_g_neg"] + f["right_g_pos"] for f in fams)
    neg = sum(f["left_g_neg"] + f["right_g_neg"] for f in fams)
    return own, neg, sum(sum(f.values()) for f in fams)


def overlap(m: dict) -> tuple[float, float] | None:
    """The angles (rad) both families reach in the study's variant (the reach map's grid), the
    stretch within which reachability leaves the split between them free; None without one."""
    w = m.get("release_by_s")
    r = m.get("reach_map", {}).get("none" if w is None else f"{w:g}")
    if r is None or r["extent_g_pos_rad"] is None or r["extent_g_neg_rad"] is None:
        return None
    lo, hi = r["extent_g_pos_rad"][0], r["extent_g_neg_rad"][1]
    return (lo, hi) if lo <= hi else None


def _in_overlap(p: dict, both: tuple[float, float] | None) -> str:
    splits = [v for v in p["family_split_rad"].values() if v is not None]
    if both is None or not splits:
        return ""
    inside = sum(both[0] <= v <= both[1] for v in splits)
    values = ", ".join(f"{v:.2f}" for v in splits)
    return (
        f" The families split at {values} rad: inside the stretch both reach "
        f"({both[0]:.2f} to {both[1]:.2f} rad on the map's grid) in {inside} of {len(splits)}."
    )


def _verdicts(m: dict) -> list[str]:
    """What the measures say, each statement computed from the metrics above."""
    lines = ["## What the measures say", ""]
    both = overlap(m)
    for name in ("surface", "surface_retry"):
        p = m["protocols"][name]
        n = len(p["per_seed"])
        two, near = p["n_charts"]["seeds_with_2"], p["seeds_split_within_0.2_rad"]
        own, neg, total = _sides(p)
        holds = two >= 0.8 * n and near >= 0.8 * n
        lines.append(
            f"- `{name}`: two charts in {two} of {n} seeds, the classifier's switch within "
            f"0.2 rad of the reachability boundary in {near} of {n}: the paper's two-chart "
            f"structure split at the boundary {'appears' if holds else 'does not appear'} "
            f"(taken as at least 80% of seeds on both). {own} of {total} solutions use their "
            f"side's family (g < 0 left, g > 0 right); {neg} use g < 0; the families split "
            f"within 0.2 rad of the boundary in {p['seeds_family_split_within_0.2_rad']} of {n} "
            "seeds." + _in_overlap(p, both)
        )
    for surface, interior, label in (
        ("surface", "interior", "the paper's protocol"),
        ("surface_retry", "interior_retry", "with the retry"),
    ):
        lines.append(_dimension_line(m["protocols"], surface, interior, label))
    lines.append("")
    return lines


def _dimension_line(protocols: dict, surface: str, interior: str, label: str) -> str:
    surf, inner = protocols.get(surface), protocols.get(interior)
    if surf is None or inner is None:
        return f"- Intrinsic dimension, {label}: not measured."
    ds = _most_common(surf["intrinsic_dim_counts"])
    di = _most_common(inner["intrinsic_dim_counts"])
    follows = ds == 1 and di == 2
    a, b = surf["intrinsic_dim_interval"], inner["intrinsic_dim_interval"]
    apart = a is not None and b is not None and (a["high"] < b["low"] or b["high"] < a["low"])
    spread = "do not overlap" if apart else "overlap: the means alone do not separate them"
    return (
        f"- Intrinsic dimension, {label}: surface task (1-D) {_interval(a)}, most common per "
        f"chart {ds}; interior task (2-D) {_interval(b)}, most common per chart {di}. The most "
        f"common dimension {'follows' if follows else 'does not follow'} the task space's (1 on "
        f"the surface, 2 in the interior); the two intervals of the mean {spread}. The paper "
        "reports 2 per chart for targets on the walls and ceiling."
    )
