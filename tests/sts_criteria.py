"""The physical acceptance criteria of issues 3 and 4, computed with Pinocchio directly (not through
``pinsts.dynamics``): standing at the end, stillness, CoM over the foot support, joint limits."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

UPRIGHT_DEG = 3.0  # shank, thigh and trunk within this of vertical at T
STILL = 0.05  # every joint speed below this at T [rad/s]
LIMIT_SLACK_DEG = 1.0  # joint ranges respected to within this over the whole motion


def whole_body_com_x(agent, q: np.ndarray) -> float:
    """World x [m] of the agent's whole-body CoM, every link included (the fixed root link too)."""
    model = agent.model
    data = model.createData()
    pin.forwardKinematics(model, data, q)
    masses = np.array([model.inertias[i].mass for i in range(model.njoints)])
    centres = np.array([data.oMi[i].act(model.inertias[i].lever) for i in range(model.njoints)])
    com = masses @ centres / masses.sum()
    return float(agent.base.act(com)[0])


def limit_violation_deg(agent, Q: np.ndarray) -> float:
    """Largest excursion [deg] of any joint outside its range over the trajectory Q (K, 5) (0 if none)."""
    lo, hi = agent.model.lowerPositionLimit, agent.model.upperPositionLimit
    excess = np.maximum(lo - Q, 0.0) + np.maximum(Q - hi, 0.0)
    return float(np.degrees(excess.max()))


def worst_limit(agent, Q: np.ndarray) -> str:
    """'joint at step k' where the trajectory Q (K, 5) leaves a joint range the most (for messages)."""
    lo, hi = agent.model.lowerPositionLimit, agent.model.upperPositionLimit
    excess = np.maximum(lo - Q, 0.0) + np.maximum(Q - hi, 0.0)
    k, j = np.unravel_index(np.argmax(excess), excess.shape)
    side = "below" if Q[k, j] < lo[j] else "above"
    return f"{agent.model.names[int(j) + 1]} {side} its range at knot {int(k)}"


def standing(agent, Q: np.ndarray, V: np.ndarray) -> dict:
    """The numbers behind the human standing criteria for a trajectory Q, V (K, 5)."""
    heel, toe = agent.support
    return {
        "segments_deg": np.degrees(np.abs(np.cumsum(Q[-1, :3]))),  # shank, thigh, trunk from vertical
        "max_speed": float(np.abs(V[-1]).max()),
        "com_x": whole_body_com_x(agent, Q[-1]),
        "support": (heel, toe),
        "limit_violation_deg": limit_violation_deg(agent, Q),
    }


def assert_stands(agent, Q: np.ndarray, V: np.ndarray, label: str = "") -> None:
    """Issue 3's criteria: shank, thigh and trunk within 3 deg of vertical at T, joint speeds below
    0.05 rad/s, whole-body CoM x over the foot support, no joint range exceeded by more than 1 deg."""
    s = standing(agent, Q, V)
    heel, toe = s["support"]
    problems = []
    if np.any(s["segments_deg"] > UPRIGHT_DEG):
        problems.append(
            f"segments {np.round(s['segments_deg'], 2).tolist()} deg from vertical (> {UPRIGHT_DEG})"
        )
    if s["max_speed"] >= STILL:
        problems.append(f"fastest joint {s['max_speed']:.4f} rad/s at T (>= {STILL})")
    if not heel <= s["com_x"] <= toe:
        problems.append(f"CoM x {s['com_x']:.4f} m outside the support [{heel:.4f}, {toe:.4f}]")
    if s["limit_violation_deg"] > LIMIT_SLACK_DEG:
        problems.append(
            f"joint limits exceeded by {s['limit_violation_deg']:.2f} deg ({worst_limit(agent, Q)})"
        )
    assert not problems, f"{label}: " + "; ".join(problems)


def rms(a: np.ndarray) -> float:
    """Root mean square over time of a signal (T,) or of a vector signal's norm (T, n)."""
    a = np.asarray(a)
    return float(np.sqrt(np.mean(a**2 if a.ndim == 1 else np.sum(a**2, axis=1))))
