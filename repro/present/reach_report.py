"""REPORT.md of `repro reach` (`make reach`, `repro.study.reach`), from its metrics alone: the
context `reach_context` computes (every number formatted, every verdict decided from the
metrics) and the template ``REACH.md.j2`` that words it (`repro.present.render`), as REPORT.md,
SWEEP.md and ABLATION.md are."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from repro.present.render import render

__all__ = [
    "HOLDS_SHARE",
    "overlap",
    "reach_context",
    "reach_markdown",
    "verdicts_context",
    "verdicts_markdown",
]

HOLDS_SHARE = 0.8
"""Share of seeds with two charts and with the classifier's switch within 0.2 rad of the
reachability boundary for the paper's two-chart structure to count as appearing."""


def _rad(v) -> str:
    return "-" if v is None else f"{v:.2f}"


def _extent(e) -> str:
    return "none" if e is None else f"{e[0]:.2f} to {e[1]:.2f} rad"


def _interval(iv, fmt: str = ".2f") -> str:
    if iv is None:
        return "-"
    return f"{iv['mean']:{fmt}} [{iv['low']:{fmt}}, {iv['high']:{fmt}}] ({iv['n']} seeds)"


def _most_common(counts: Mapping[str, int]) -> int | None:
    return int(max(counts, key=lambda k: counts[k])) if counts else None


def overlap(m: Mapping[str, Any]) -> tuple[float, float] | None:
    """The angles (rad) both families reach in the study's variant (the reach map's grid), the
    stretch within which reachability leaves the split between them free; None without one."""
    w = m.get("release_by_s")
    r = m.get("reach_map", {}).get("none" if w is None else f"{w:g}")
    if r is None or r["extent_g_pos_rad"] is None or r["extent_g_neg_rad"] is None:
        return None
    lo, hi = r["extent_g_pos_rad"][0], r["extent_g_neg_rad"][1]
    return (lo, hi) if lo <= hi else None


def _window_rows(m: Mapping[str, Any]) -> list[dict[str, str]]:
    rows = []
    for name, r in m["reach_map"].items():
        neither = sum(not (t["g_pos"] or t["g_neg"]) for t in r["targets"])
        rows.append(
            {
                "window": "none (the paper's domain)" if name == "none" else f"{name} s",
                "g_pos": _extent(r["extent_g_pos_rad"]),
                "g_neg": _extent(r["extent_g_neg_rad"]),
                "boundary": _rad(r["boundary_rad"]),
                "neither": f"{neither} of {len(r['targets'])}",
            }
        )
    return rows


def _protocol(name: str, p: Mapping[str, Any], surface: bool) -> dict[str, Any]:
    """One protocol's table rows and the numbers of the paragraph below it."""
    rows = []
    for seed, r in p["per_seed"].items():
        f = r["families"]
        charts = "; ".join(
            f"{c['left']}L/{c['right']}R, {c['g_pos']}+/{c['g_neg']}-, "
            f"d={'-' if c['intrinsic_dim'] is None else c['intrinsic_dim']}"
            for c in r["charts"]
        )
        switches = ", ".join(f"{a:.2f}" for a in r["switches_rad"]) or "-"
        rows.append(
            {
                "seed": seed,
                "solved": f"{r['solved']}/{r['tasks']}",
                "n_charts": r["n_charts"],
                "switches": switches if surface else "n/a",
                "split": _rad(p["split_minus_boundary_rad"][seed]),
                "left": f"{f['left_g_pos']} / {f['left_g_neg']}",
                "right": f"{f['right_g_pos']} / {f['right_g_neg']}",
                "charts": charts,
            }
        )
    dims = ", ".join(f"{k}: {v}" for k, v in p["intrinsic_dim_counts"].items()) or "none"
    return {
        "name": name,
        "description": p["description"],
        "surface": surface,
        "rows": rows,
        "n": len(p["per_seed"]),
        "solved": _interval(p["solved_interval"], ".1f"),
        "charts": _interval(p["n_charts"]["interval"]),
        "seeds_with_2": p["n_charts"]["seeds_with_2"],
        "chart_split": _interval(p.get("chart_split_interval")),
        "split_near": p.get("seeds_split_within_0.2_rad"),
        "family_split": _interval(p.get("family_split_interval")),
        "family_near": p.get("seeds_family_split_within_0.2_rad"),
        "dimension": _interval(p["intrinsic_dim_interval"]),
        "dims": dims,
    }


def _sides(p: Mapping[str, Any]) -> tuple[int, int, int]:
    """(solutions whose family is its side's: g < 0 left, g > 0 right; g < 0 anywhere; all)."""
    fams = p["families"].values()
    own = sum(f["left_g_neg"] + f["right_g_pos"] for f in fams)
    neg = sum(f["left_g_neg"] + f["right_g_neg"] for f in fams)
    return own, neg, sum(sum(f.values()) for f in fams)


def _structure(name: str, p: Mapping[str, Any], both) -> dict[str, Any]:
    """Whether the paper's two-chart structure appears under one surface protocol, and how the
    families fall on the two sides of the arm."""
    n = len(p["per_seed"])
    two, near = p["n_charts"]["seeds_with_2"], p["seeds_split_within_0.2_rad"]
    own, neg, total = _sides(p)
    splits = [v for v in p["family_split_rad"].values() if v is not None]
    inside = None
    if both is not None and splits:
        inside = {
            "angles": ", ".join(f"{v:.2f}" for v in splits),
            "lo": f"{both[0]:.2f}",
            "hi": f"{both[1]:.2f}",
            "count": sum(both[0] <= v <= both[1] for v in splits),
            "of": len(splits),
        }
    return {
        "name": name,
        "n": n,
        "two": two,
        "near": near,
        "holds": two >= HOLDS_SHARE * n and near >= HOLDS_SHARE * n,
        "holds_pct": round(100 * HOLDS_SHARE),
        "own": own,
        "neg": neg,
        "total": total,
        "family_near": p["seeds_family_split_within_0.2_rad"],
        "inside": inside,
    }


def _dimension(protocols: Mapping[str, Any], surface: str, interior: str, label: str) -> dict:
    """The intrinsic dimension on the surface (1-D task) against the interior (2-D task)."""
    surf, inner = protocols.get(surface), protocols.get(interior)
    if surf is None or inner is None:
        return {"label": label, "measured": False}
    ds = _most_common(surf["intrinsic_dim_counts"])
    di = _most_common(inner["intrinsic_dim_counts"])
    a, b = surf["intrinsic_dim_interval"], inner["intrinsic_dim_interval"]
    apart = a is not None and b is not None and (a["high"] < b["low"] or b["high"] < a["low"])
    return {
        "label": label,
        "measured": True,
        "surface": _interval(a),
        "surface_common": ds,
        "interior": _interval(b),
        "interior_common": di,
        "follows": ds == 1 and di == 2,
        "apart": apart,
    }


def verdicts_context(m: Mapping[str, Any]) -> dict[str, Any]:
    """What the measures say: the structure under each surface protocol, the dimension with and
    without the retry."""
    both = overlap(m)
    protocols = m["protocols"]
    return {
        "structures": [
            _structure(name, protocols[name], both) for name in ("surface", "surface_retry")
        ],
        "dimensions": [
            _dimension(protocols, "surface", "interior", "the paper's protocol"),
            _dimension(protocols, "surface_retry", "interior_retry", "with the retry"),
        ],
    }


def reach_context(m: Mapping[str, Any]) -> dict[str, Any]:
    """What REACH.md.j2 says, from the reach study's metrics."""
    return {
        "variant": m["variant"],
        "release_by_s": m["release_by_s"],
        "windows": _window_rows(m),
        "boundary": _rad(m["reach_boundary_rad"]),
        "n_tasks": m["n_tasks"],
        "protocols": [
            _protocol(name, p, surface=name.startswith("surface"))
            for name, p in m["protocols"].items()
        ],
        **verdicts_context(m),
    }


def reach_markdown(m: Mapping[str, Any]) -> str:
    """The reach study's REPORT.md."""
    return render("REACH.md.j2", **reach_context(m))


def verdicts_markdown(m: Mapping[str, Any]) -> str:
    """The report's last section alone ("What the measures say"), for a study's metrics that
    hold only its protocols."""
    return render("reach_verdicts.md.j2", **verdicts_context(m))
