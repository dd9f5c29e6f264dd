"""Whether a plan holds: both problems converged, the person ends standing, both agents stay within
their joint ranges and the robot's torques stay within its effort limits.

The contract of ``pinsts solve`` (exit status 0 or 3) and of ``Plan.outcome``: a plan holds when the
human assistance prediction and the robot controller both met the convergence rule, and the person the
robot controller simulates (the executed human) ends with shank, thigh and trunk within ``UPRIGHT_DEG``
of vertical and every joint slower than ``STILL``, no joint of the predicted person, the executed
person or the robot went beyond its URDF range by more than ``RANGE_TOL_DEG`` at any knot
(``range_violations``: which agent and joint, by how much, when), and no robot joint's torque went
beyond its URDF effort limit (``effort_violations``: which joint, by how much, when). A plan that does
not hold is still a plan: it is written, and its meta says why it does not hold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import PinstsError
from .ilqr import ILQRResult

UPRIGHT_DEG = 3.0  # shank, thigh and trunk within this of vertical at T [deg]
STILL = 0.05  # every joint of the person slower than this at T [rad/s]
# every joint of both agents within its URDF range to within this at every knot [deg]: the problems'
# range penalties are soft (a hinge or softplus), so a joint may touch its limit; beyond this it does not
RANGE_TOL_DEG = 0.5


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


@dataclass(frozen=True)
class EffortViolation:
    """One robot joint whose torque goes beyond its effort limit.

    Attributes
    ----------
    joint : the joint's name;  limit_N_m : its effort limit [N m]
    peak_N_m : the largest |tau| [N m], at ``peak_time_s`` [s];  excess_N_m : peak - limit [N m]
    first_s, last_s : the first and last step time beyond the limit [s];  steps : how many steps
    """

    joint: str
    limit_N_m: float
    peak_N_m: float
    excess_N_m: float
    peak_time_s: float
    first_s: float
    last_s: float
    steps: int

    def phrase(self) -> str:
        return (
            f"the robot's {self.joint} torque exceeds its {self.limit_N_m:g} N m limit by {self.excess_N_m:.1f} N m "
            f"({100 * self.peak_N_m / self.limit_N_m:.0f}%) at t = {self.peak_time_s:.2f} s "
            f"(beyond it from {self.first_s:.2f} to {self.last_s:.2f} s)"
        )


def effort_violations(tau: np.ndarray, limit: np.ndarray, names, dt: float) -> list[EffortViolation]:
    """The joints whose torques tau (T, nr) [N m] go beyond ``limit`` (nr,) [N m]; step t is at t dt [s]."""
    out = []
    for j, name in enumerate(names):
        beyond = np.flatnonzero(np.abs(tau[:, j]) > limit[j])
        if beyond.size:
            t = int(np.argmax(np.abs(tau[:, j])))
            peak = float(abs(tau[t, j]))
            out.append(EffortViolation(
                name, float(limit[j]), peak, peak - float(limit[j]), t * dt, beyond[0] * dt, beyond[-1] * dt,
                int(beyond.size),
            ))
    return out


@dataclass(frozen=True)
class RangeViolation:
    """One joint of one agent that goes beyond its range by more than the tolerance.

    Attributes
    ----------
    agent : whose joint, as the phrase says it: "person" (the executed human), "predicted person" or "robot"
    joint : the joint's name;  lower_deg, upper_deg : its range [deg]
    excess_deg : the largest distance outside the range [deg], at ``peak_time_s`` [s]
    first_s, last_s : the first and last knot time beyond the range by more than the tolerance [s]
    knots : how many knots are beyond it
    """

    agent: str
    joint: str
    lower_deg: float
    upper_deg: float
    excess_deg: float
    peak_time_s: float
    first_s: float
    last_s: float
    knots: int

    def phrase(self) -> str:
        return (
            f"the {self.agent}'s {self.joint} passes its range [{self.lower_deg:g}, {self.upper_deg:g}] deg "
            f"by {self.excess_deg:.1f} deg at t = {self.peak_time_s:.2f} s "
            f"(beyond it from {self.first_s:.2f} to {self.last_s:.2f} s)"
        )


def range_violations(
    Q: np.ndarray, lower: np.ndarray, upper: np.ndarray, names, dt: float, tol_deg: float = RANGE_TOL_DEG,
    agent: str = "person",
) -> list[RangeViolation]:
    """The joints whose angles Q (K, n) [rad] leave their range [lower, upper] (n,) [rad] by more than
    ``tol_deg`` [deg] at some knot; knot k is at k dt [s]. One ``RangeViolation`` of ``agent`` per such
    joint, in the order of ``names`` (n,)."""
    Q = np.asarray(Q, dtype=float)
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if Q.ndim != 2 or lower.shape != (Q.shape[1],) or upper.shape != lower.shape or len(names) != Q.shape[1]:
        raise PinstsError(
            f"range_violations needs Q (K, n) and n limits and names: Q {Q.shape}, lower {lower.shape}, "
            f"upper {upper.shape}, {len(names)} names"
        )
    excess = np.degrees(np.maximum(lower - Q, 0.0) + np.maximum(Q - upper, 0.0))  # (K, n), 0 inside
    out = []
    for j in np.flatnonzero(np.any(excess > tol_deg, axis=0)):
        beyond = np.flatnonzero(excess[:, j] > tol_deg)
        t = int(np.argmax(excess[:, j]))
        out.append(RangeViolation(
            # the range rounded to 1e-9 deg: the URDF's degrees, not their radians' round trip
            agent, names[j], round(float(np.degrees(lower[j])), 9), round(float(np.degrees(upper[j])), 9),
            float(excess[t, j]),
            t * dt, beyond[0] * dt, beyond[-1] * dt, int(beyond.size),
        ))
    return out


def finite(result: ILQRResult) -> bool:
    """Whether a result's states and controls are all finite (a rollout that did not diverge)."""
    return bool(np.all(np.isfinite(result.X)) and np.all(np.isfinite(result.U)))


def assess(human: ILQRResult, robot: ILQRResult | None, violations=(), ranges=()) -> Outcome:
    """The outcome of a plan made of the human problem's result and the robot controller's (or None),
    the robot's effort-limit ``violations`` (``effort_violations``) and both agents' joint-range
    violations ``ranges`` (``range_violations``)."""
    reasons = []
    if robot is not None and not finite(robot):
        reasons.append(f"the robot problem's rollout diverged ({robot.status}, {robot.iterations} iterations): "
                       "no executed motion")
        reasons.extend(r.phrase() for r in ranges)  # the prediction's, which is still a motion
        nan = np.full(3, np.nan)
        return Outcome(False, tuple(reasons), nan, float("nan"))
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
    reasons.extend(r.phrase() for r in ranges)
    reasons.extend(v.phrase() for v in violations)
    return Outcome(not reasons, tuple(reasons), segments, speed)
