"""Named variants of the dart domain: the same arm and room with one physical setting changed.

``"default"`` is the domain as section 4 of the paper describes it. ``"reach"`` gives the hand a
release window: the dart slips from the hand at the latest ``release_by`` seconds after the
start (a grip that cannot hold the dart through the whole swing). Why that setting: the only
motor is the elbow's, limited to 20 N m, so the angle the arm has swept by a given time is
bounded; the hand's velocity turns with the swing (a g > 0 swing throws up and to the right
early and to the left late, a g < 0 swing the mirror image), so a release deadline bounds how
far round each swing can throw. With 0.21 s a g > 0 swing no longer reaches the left wall
and a g < 0 swing no longer reaches the right one, while both still reach the targets above
the arm (`repro reach` measures it).

The variant is a task option: ``dmc_dart.load("throw", task_kwargs={"variant": "reach"})``; the
fast engine (`repro.learning.engine.Engine(variant=...)`) applies the same window, and a run
records its variant in its config (``[domain] variant``).
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Variant:
    """One variant's settings."""

    name: str
    release_by: float | None = None
    """(s) the dart leaves the hand at the latest at this time; None: no window (the policy's
    release command alone decides, up to the end of its movement)."""
    description: str = ""


VARIANTS: dict[str, Variant] = {
    "default": Variant("default", None, "the paper's domain"),
    "reach": Variant(
        "reach",
        0.21,
        "release window: the dart leaves the hand by 0.21 s, so each swing reaches one side",
    ),
}
DEFAULT_VARIANT = "default"


def get_variant(name: str | Variant) -> Variant:
    """The variant called `name` (a `Variant` is returned as it is), or ValueError naming the
    known ones."""
    if isinstance(name, Variant):
        return name
    try:
        return VARIANTS[name]
    except (KeyError, TypeError):
        raise ValueError(
            f"unknown domain variant {name!r}; the dart domain has {', '.join(VARIANTS)}"
        ) from None


def release_deadline_step(variant: Variant, dt: float) -> int | None:
    """The control step by which the dart has left the hand (None: no window).

    The release at step r lets go of the dart at the state reached after r steps (time r dt);
    the deadline is the step whose start time is ``release_by``.
    """
    if variant.release_by is None:
        return None
    return int(round(variant.release_by / dt))
