"""A solution's curves over time, as a biomechanist reads them (``pinsts plot``, the replay page's panel).

One figure, one column per joint (base to tip), rows:

1. the person's joint angles [deg]: the human assistance prediction (eq. 7, solid) and the person the
   robot controller simulates (the executed human, eq. 8, dashed), the URDF range shaded beyond it;
2. the robot's joint angles [deg], its range shaded beyond it (with a robot);
3. the person's joint torques per kg of body mass [N m/kg] (predicted and executed), the URDF effort
   limit (``HUMAN_EFFORT`` / m) shaded beyond it;
4. the robot's joint torques per kg of the person's body mass [N m/kg] (the person's scale: the robot's
   share of the rise reads against row 3), its effort limit / m shaded beyond it, the peak as a
   percentage of the limit in the title (with a robot);
5. the interaction force on the person's hand in % of body weight (m g): the predicted F* (``force``,
   solid) and the robot problem's F' (``robot_force``, dashed), horizontal x and vertical z.

Angles are drawn at the knots (``time``, T + 1), torques and forces held over each step (T, step t from
``time[t]`` to ``time[t+1]``). A limit far outside the curves is not drawn to scale (the axis follows the
curves); every panel's title gives its joint's range or limit.

matplotlib's object API (``matplotlib.figure.Figure``, the Agg canvas): no pyplot, no screen, no state.
"""

from __future__ import annotations

import base64
import io
import os

import numpy as np

from ..atomic import write_atomic
from ..checks import check_writable
from ..errors import PinstsError
from ..joints import Joints, human_joints, robot_joints
from ..solution import Solution, load

G = 9.81  # m/s^2, the gravity of the plants (Pinocchio's default model.gravity)
FORMATS = ("png", "svg", "pdf")  # by the output file's extension
DPI = 100
PANEL_DPI = 80  # the replay page's panel
HUMAN_COLOR = "#3366d9"  # the URDFs' colours (urdf.COLORS)
ROBOT_COLOR = "#f28c1a"
EXECUTED_COLOR = "#1b2f66"  # the person the robot controller simulates: a darker blue
LIMIT_COLOR = "0.85"
FORCE_COLORS = {"x": "#2a9d8f", "z": "#c0392b"}
# the prediction wide and pale, what was executed thin and dashed on top: both show where they agree
# (one curve alone: plain)
_LINES = {
    "-": {"ls": "-", "lw": 2.4, "alpha": 0.6},
    "--": {"ls": "--", "lw": 1.2},
    "alone": {"ls": "-", "lw": 1.5},
}


def _solution(solution: Solution | str | os.PathLike) -> Solution:
    return solution if isinstance(solution, Solution) else load(solution)


def _held(t: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """A step signal u (T,) held from t[k] to t[k+1] (t (T+1,)): points for a 'post' step line."""
    return t, np.append(u, u[-1])


def _shown(x: float) -> str:
    """A limit to a tenth, without a negative zero."""
    return f"{round(x, 1) + 0.0:g}"


def _shade_beyond(ax, lower: float, upper: float) -> None:
    """Grey beyond [lower, upper] (only what falls inside the axis' view shows)."""
    ax.axhspan(upper, upper + 1e6, color=LIMIT_COLOR, zorder=0, lw=0)
    ax.axhspan(lower - 1e6, lower, color=LIMIT_COLOR, zorder=0, lw=0)


def _fit(ax, curves: list[np.ndarray], lower: float, upper: float, floor: float) -> None:
    """The y view: the curves with a margin (at least ``floor``), and a limit too when it is near."""
    lo = min(float(np.min(c)) for c in curves)
    hi = max(float(np.max(c)) for c in curves)
    pad = max(0.15 * (hi - lo), floor)
    lo, hi = lo - pad, hi + pad
    if lower > lo - 2 * pad:  # a limit within two margins of the curves: show it whole
        lo = min(lo, lower - 0.3 * pad)
    if upper < hi + 2 * pad:
        hi = max(hi, upper + 0.3 * pad)
    ax.set_ylim(lo, hi)


def _angles(ax, t, series, joints: Joints, j: int) -> None:
    """Joint j's angle curves [deg] (``series``: (label, Q (T+1, n) [rad], colour, line style))."""
    lower, upper = np.degrees(joints.lower[j]), np.degrees(joints.upper[j])
    curves = []
    for label, Q, color, style in series:
        q = np.degrees(Q[:, j])
        ax.plot(t, q, color=color, **_LINES[style], label=label)
        curves.append(q)
    _shade_beyond(ax, lower, upper)
    _fit(ax, curves, lower, upper, floor=2.0)
    ax.set_title(f"{joints.names[j]}  range [{_shown(lower)}, {_shown(upper)}] deg", fontsize=9)


def _torques(ax, t, series, joints: Joints, j: int, mass: float, peak_of_limit: bool) -> None:
    """Joint j's torque per kg curves [N m/kg] (``series``: (label, tau (T, n) [N m], colour, style)),
    divided by the person's ``mass`` [kg]; ``peak_of_limit``: the peak as a % of the limit in the title."""
    limit = joints.effort[j] / mass
    curves = []
    for label, tau, color, style in series:
        x, y = _held(t, tau[:, j] / mass)
        ax.step(x, y, where="post", color=color, **_LINES[style], label=label)
        curves.append(y)
    _shade_beyond(ax, -limit, limit)
    _fit(ax, curves, -limit, limit, floor=0.1)
    title = f"{joints.names[j]}  limit ±{limit:.3g}"
    if peak_of_limit:
        peak = max(float(np.max(np.abs(c))) for c in curves)
        title += f"  (peak {100 * peak / limit:.0f}%)"
    ax.set_title(title, fontsize=9)


def _forces(ax, s: Solution) -> None:
    """F* and F' [% m g], x and z, held over each step."""
    weight = s.mass * G
    series = [("F* predicted", s.force, "-" if s.has_robot else "alone")]
    if s.has_robot:
        series.append(("F' robot problem", s.robot_force, "--"))
    for label, F, style in series:
        for k, axis in enumerate("xz"):
            x, y = _held(s.time, 100 * F[:, k] / weight)
            ax.step(x, y, where="post", color=FORCE_COLORS[axis], **_LINES[style], label=f"{label}, {axis}")
    ax.axhline(0.0, color="0.5", lw=0.6)
    ax.set_ylabel("hand force [% body weight]")
    ax.set_title(
        f"interaction force on the person's hand, % of m g = {weight:.0f} N (x forward, z up)", fontsize=9
    )
    ax.legend(fontsize=8, ncol=4 if s.has_robot else 2, loc="best")


def _joint_rows(s: Solution, human: Joints, robot: Joints | None) -> list[tuple[str, Joints, object]]:
    """The rows of joint panels, top to bottom: (y label, the joints, ``draw(ax, j)`` for joint j)."""
    t, m = s.time, s.mass
    person = [("predicted", s.human_q, HUMAN_COLOR, "-" if robot else "alone")]
    person_tau = [("predicted", s.human_tau, HUMAN_COLOR, "-" if robot else "alone")]
    if robot is None:
        return [
            ("person: angle [deg]", human, lambda ax, j: _angles(ax, t, person, human, j)),
            ("person: torque [N m/kg]", human, lambda ax, j: _torques(ax, t, person_tau, human, j, m, False)),
        ]
    person.append(("executed", s.executed_human_q, EXECUTED_COLOR, "--"))
    person_tau.append(("executed", s.executed_human_tau, EXECUTED_COLOR, "--"))
    robot_q = [("robot", s.robot_q, ROBOT_COLOR, "alone")]
    robot_tau = [("robot", s.robot_tau, ROBOT_COLOR, "alone")]
    return [
        ("person: angle [deg]", human, lambda ax, j: _angles(ax, t, person, human, j)),
        ("robot: angle [deg]", robot, lambda ax, j: _angles(ax, t, robot_q, robot, j)),
        ("person: torque [N m/kg]", human, lambda ax, j: _torques(ax, t, person_tau, human, j, m, False)),
        ("robot: torque / m [N m/kg]", robot, lambda ax, j: _torques(ax, t, robot_tau, robot, j, m, True)),
    ]


def figure(solution: Solution | str | os.PathLike, dpi: int = DPI):
    """The curves of ``solution`` (a ``Solution`` or a solution file's path) as a matplotlib ``Figure``
    (module docstring for the panels)."""
    from matplotlib.figure import Figure

    s = _solution(solution)
    human = human_joints(s)
    robot = robot_joints(s) if s.has_robot else None
    rows = _joint_rows(s, human, robot)
    ncols = max(len(joints.names) for _, joints, _ in rows)
    height = 2.3 * (len(rows) + 1) + 0.6  # [in], the force's row last
    fig = Figure(figsize=(3.0 * ncols, height), dpi=dpi)  # placed by hand: a layout engine triples the time
    grid = fig.add_gridspec(
        len(rows) + 1, ncols, left=0.055, right=0.99, bottom=0.45 / height, top=1 - 0.75 / height,
        hspace=0.5, wspace=0.28,
    )  # fmt: skip
    for r, (label, joints, draw) in enumerate(rows):
        for j in range(len(joints.names)):
            ax = fig.add_subplot(grid[r, j])
            draw(ax, j)
            ax.tick_params(labelsize=8)
            ax.grid(True, alpha=0.3)
            if j == 0:
                ax.set_ylabel(label, fontsize=9)
                if len(ax.lines) > 1:  # the person predicted and executed
                    ax.legend(fontsize=7, loc="best")
    ax = fig.add_subplot(grid[len(rows), :])
    _forces(ax, s)
    ax.set_xlabel("time [s]")
    R = ", ".join(f"{w:g}" for w in s.weights)
    method = s.meta.get("method", "?")
    title = f"{s.mass:g} kg, {s.height:g} m, R = ({R}), method {method}"
    fig.suptitle(title, fontsize=11, y=1 - 0.12 / height)
    return fig


def image_bytes(solution: Solution | str | os.PathLike, fmt: str = "png", dpi: int = DPI) -> bytes:
    """The figure encoded as ``fmt`` (png, svg or pdf)."""
    buffer = io.BytesIO()
    figure(solution, dpi).savefig(buffer, format=fmt)
    return buffer.getvalue()


def check_image_path(path: str | os.PathLike) -> tuple[str, str]:
    """The output image's path and format (its extension: png, svg or pdf), refused in one line if it
    cannot be written or has another extension. Called before any work."""
    path = check_writable(path)
    fmt = os.path.splitext(path)[1].lstrip(".").lower()
    if fmt not in FORMATS:
        raise PinstsError(
            f"cannot draw {path}: the extension must be one of {', '.join('.' + f for f in FORMATS)}"
        )
    return path, fmt


def plot_solution(solution: Solution | str | os.PathLike, path: str | os.PathLike, dpi: int = DPI) -> str:
    """Draw the curves of ``solution`` into ``path`` (its extension: .png, .svg or .pdf), atomically.
    Returns the path."""
    path, fmt = check_image_path(path)
    data = image_bytes(solution, fmt, dpi)

    def write(tmp: str) -> None:
        with open(tmp, "wb") as f:
            f.write(data)

    return write_atomic(path, write, suffix="." + fmt)


PANEL_ID = "pinsts-curves"


def html_panel(solution: Solution | str | os.PathLike, dpi: int = PANEL_DPI) -> str:
    """The figure as an HTML block: a PNG inlined as base64 (no external URL), full width."""
    png = base64.b64encode(image_bytes(solution, "png", dpi)).decode("ascii")
    return (
        f'<div id="{PANEL_ID}" style="background:#fff;padding:8px 0;text-align:center">'
        '<img alt="joint angles, torques per kg and the interaction force over time" '
        f'style="max-width:100%;height:auto" src="data:image/png;base64,{png}"></div>'
    )
