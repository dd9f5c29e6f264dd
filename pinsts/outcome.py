"""Whether a plan holds: both problems converged and the person ends standing.

The contract of ``pinsts solve`` (exit status 0 or 3) and of ``Plan.outcome``: a plan holds when the
human assistance prediction and the robot controller both met the convergence rule, and the person the
robot controller simulates (the executed human) ends with shank, thigh and trunk within ``UPRIGHT_DEG``
of vertical and every joint slower than ``STILL``. A plan that does not hold is still a plan: it is
written, and its meta says why it does not hold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .ilqr import ILQRResult

UPRIGHT_DEG = 3.0  # shank, thigh and trunk within this of vertical at T [deg]
STILL = 0.05  # every joint of the person slower than this at T [rad/s]


def segments_from_vertical_deg(q: np.ndarray) -> np.ndarray:
    """Absolute angles [deg] of shank, thigh and trunk from vertical for the human joint angles q (5,)
    [rad]: the cumulative sums of ankle, knee and hip."""
    return np.degrees(np.abs(np.cumsum(q[:3])))


@dataclass(frozen=True)
class Outcome:
    """Whether a plan holds, and why not.

    Attributes
    ----------
    ok : True when both problems converged and the person ends standing
    reasons : one short phrase per failed criterion (empty when ok)
    segments_deg : (3,) shank, thigh, trunk from vertical at T [deg] (the executed human's)
    max_joint_speed : fastest joint of the person at T [rad/s]
    """

    ok: bool
    reasons: tuple[str, ...]
    segments_deg: np.ndarray
    max_joint_speed: float

    def summary(self) -> dict:
        """JSON-able: ok, reasons, the final posture's figures."""
        return {
            "ok": self.ok,
            "reasons": list(self.reasons),
            "human_segments_from_vertical_deg": np.round(self.segments_deg, 3).tolist(),
            "max_joint_speed": self.max_joint_speed,
        }


def final_human_state(human: ILQRResult, robot: ILQRResult | None) -> tuple[np.ndarray, np.ndarray]:
    """q (5,) [rad] and v (5,) [rad/s] of the person at T: the executed human of the robot controller's
    coupled state ``[q_H, q_R, v_H, v_R]`` when there is one, else the human problem's own ``[q_H, v_H]``
    (the layout of ``dynamics.Plant``: ``human_q``, ``human_v``; the human's joints are half the width of
    its own state)."""
    nh = human.X.shape[1] // 2
    x = (human if robot is None else robot).X[-1]
    nv = x.shape[0] // 2
    return x[:nh], x[nv : nv + nh]


def assess(human: ILQRResult, robot: ILQRResult | None) -> Outcome:
    """The outcome of a plan made of the human problem's result and the robot controller's (or None)."""
    reasons = []
    for name, result in (("human", human), ("robot", robot)):
        if result is not None and not result.converged:
            reasons.append(f"the {name} problem did not converge ({result.status}, {result.iterations} iterations)")
    q, v = final_human_state(human, robot)
    segments = segments_from_vertical_deg(q)
    speed = float(np.max(np.abs(v)))
    if not np.all(np.isfinite(segments)) or np.any(segments > UPRIGHT_DEG):
        shown = ", ".join(f"{a:.1f}" for a in segments)
        reasons.append(f"the person does not end standing (shank/thigh/trunk {shown} deg from vertical, "
                       f"at most {UPRIGHT_DEG:g})")
    if not np.isfinite(speed) or speed >= STILL:
        reasons.append(f"the person is still moving at the end ({speed:.3f} rad/s, at most {STILL:g})")
    return Outcome(not reasons, tuple(reasons), segments, speed)
