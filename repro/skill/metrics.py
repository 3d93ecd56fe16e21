"""How close a predicted policy is to a known good one: figure 5's error and measures beside it.

All functions are pure (arrays in, arrays out). ``pred`` and ``truth`` are (n, 37) policies
``[lambda, g, w_1..w_35]``: the skill's prediction and the held-out task's known good solution
theta*.

``relative_error``
    The paper's figure 5 metric, ``||theta_pred - theta*|| / ||theta*||``. It depends on how
    theta is scaled and offset, and most of theta here changes no throw (weights whose basis
    function is not active before the release, a goal g far past the joint range where the
    desired angle is clipped), so it is kept for comparability and reported beside the rest.
``absolute_error``
    ``||theta_pred - theta*||``: the same without the normalisation by ``||theta*||``.
``error_by_group``
    Each parameter group's part of the relative error, ``||(theta_pred - theta*)_G|| /
    ||theta*||`` for G in lambda, g, weights: their squares add up to the relative error's square
    (a diagnostic: which group the headline measures).
``squared_errors``
    Per group (lambda, g, active weights, inactive weights: `repro.learning.dmp.DMP.active_basis` of
    theta*), the squared error of the prediction and of the training solutions' mean. Summed over
    tasks they give ``R^2 = 1 - sum ||pred - theta*||^2 / sum ||mean - theta*||^2``: the share of
    the solutions' task-driven variation that the skill predicts (`r_squared`), which does not
    depend on how a group is scaled.
``motion_error``
    The relative error of what the policy asks the arm to do: the desired angle of the actuated
    joint from t = 0 to theta*'s release, ``||q_pred - q*|| / ||q*||``, on the DMP's unclipped
    trajectory (the primary measure). With ``clipped=True`` on the trajectory clipped to the
    joint range (what the motor tracks): its numerator can only shrink (the clip moves no two
    angles further apart), and where theta*'s desired angle sits at the clip (+-2.5 rad) any
    prediction past the clip scores zero error there, however far it is from theta*; so it is
    usually the lower of the two and hides errors of g and the weights that the clip masks.
``release_errors``
    Where and how the dart leaves the hand: the release position error (m) and the relative
    error of the release velocity ``||v_pred - v*|| / ||v*||``.
"""

from __future__ import annotations

import numpy as np

from repro.learning.dmp import DMP, GOAL, LAMBDA, WEIGHTS

__all__ = [
    "GROUPS",
    "R2_GROUPS",
    "relative_error",
    "absolute_error",
    "error_by_group",
    "squared_errors",
    "r_squared",
    "motion_error",
    "release_errors",
]

GROUPS = ("lambda", "g", "weights")
"""Parameter groups of `error_by_group`."""
R2_GROUPS = ("lambda", "g", "active_weights", "inactive_weights")
"""Parameter groups of `squared_errors` and `r_squared`."""


def _pair(pred, truth) -> tuple[np.ndarray, np.ndarray]:
    p = np.atleast_2d(np.asarray(pred, dtype=float))
    t = np.atleast_2d(np.asarray(truth, dtype=float))
    if p.shape != t.shape:
        raise ValueError(f"predicted {p.shape} and truth {t.shape} differ in shape")
    return p, t


def relative_error(pred, truth) -> np.ndarray:
    """||theta_pred - theta*|| / ||theta*|| per row (the paper's figure 5)."""
    p, t = _pair(pred, truth)
    norm = np.linalg.norm(t, axis=1)
    if np.any(norm == 0):
        raise ValueError("a true policy is the zero vector: relative error undefined")
    return np.linalg.norm(p - t, axis=1) / norm


def absolute_error(pred, truth) -> np.ndarray:
    """||theta_pred - theta*|| per row."""
    p, t = _pair(pred, truth)
    return np.linalg.norm(p - t, axis=1)


def error_by_group(pred, truth) -> dict[str, np.ndarray]:
    """Each group's part of the relative error: ||(pred - truth)_G|| / ||truth|| per row."""
    p, t = _pair(pred, truth)
    norm = np.linalg.norm(t, axis=1)
    d = p - t
    cols = {"lambda": slice(LAMBDA, LAMBDA + 1), "g": slice(GOAL, GOAL + 1), "weights": WEIGHTS}
    return {name: np.linalg.norm(d[:, c], axis=1) / norm for name, c in cols.items()}


def _group_masks(truth: np.ndarray, dmp: DMP) -> dict[str, np.ndarray]:
    n, dim = truth.shape
    active = dmp.active_basis(truth)
    masks = {name: np.zeros((n, dim), dtype=bool) for name in R2_GROUPS}
    masks["lambda"][:, LAMBDA] = True
    masks["g"][:, GOAL] = True
    masks["active_weights"][:, WEIGHTS] = active
    masks["inactive_weights"][:, WEIGHTS] = ~active
    return masks


def squared_errors(pred, truth, mean, dmp: DMP) -> dict[str, dict[str, np.ndarray]]:
    """Per R2 group: {"pred": (n,), "mean": (n,)} squared errors of the prediction and of `mean`.

    `mean` is (37,), the mean of the training solutions. The weights are split by which basis
    functions are active before theta*'s release.
    """
    p, t = _pair(pred, truth)
    m = np.broadcast_to(np.asarray(mean, dtype=float), t.shape)
    out = {}
    for name, mask in _group_masks(t, dmp).items():
        out[name] = {
            "pred": np.sum(np.where(mask, (p - t) ** 2, 0.0), axis=1),
            "mean": np.sum(np.where(mask, (m - t) ** 2, 0.0), axis=1),
        }
    return out


def r_squared(sq_pred, sq_mean) -> float:
    """1 - sum(sq_pred) / sum(sq_mean); NaN where the mean already has no error."""
    a = float(np.sum(sq_pred))
    b = float(np.sum(sq_mean))
    return 1.0 - a / b if b > 0 else float("nan")


def motion_error(pred, truth, dmp: DMP, *, clipped: bool = False) -> np.ndarray:
    """Relative error of the desired joint-2 trajectory from t = 0 to theta*'s release:
    unclipped (default), or clipped to the joint range (``clipped=True``; see the module
    docstring for why it is usually lower)."""
    p, t = _pair(pred, truth)
    r = dmp.release_steps(t)
    n_steps = int(max(int(r.max()), 1))
    qp, _ = dmp.trajectory(p, n_steps=n_steps, clip=clipped)
    qt, _ = dmp.trajectory(t, n_steps=n_steps, clip=clipped)
    upto = np.arange(qp.shape[1])[None, :] < np.maximum(r, 1)[:, None]
    num = np.sqrt(np.sum(np.where(upto, (qp - qt) ** 2, 0.0), axis=1))
    den = np.sqrt(np.sum(np.where(upto, qt**2, 0.0), axis=1))
    return num / np.maximum(den, 1e-12)


def release_errors(pos_pred, vel_pred, pos_true, vel_true) -> tuple[np.ndarray, np.ndarray]:
    """(position error in m, relative velocity error) of the dart's release state, per row."""
    pp, pt = _pair(pos_pred, pos_true)
    vp, vt = _pair(vel_pred, vel_true)
    speed = np.maximum(np.linalg.norm(vt, axis=1), 1e-12)
    return np.linalg.norm(pp - pt, axis=1), np.linalg.norm(vp - vt, axis=1) / speed
