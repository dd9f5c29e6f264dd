"""Demonstrations (paper Sections III-C, III-D; docs/design.md): the record of one solved situation.

A demonstration is a solved standard problem (no imitation term): the situation ``(m, h, R)``, the CP
weights of both problems, and each agent's joint-angle trajectory projected on that agent's basis
(eq. 12: ``w_x = Psi^+ x_theta``; the basis is sampled at the T+1 knots of the states).

What predicts one (``nearest``, ``predictors``) and the file that holds many (``library``) are their
own modules; this one builds no problem.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .situation import Situation


@dataclass(frozen=True, eq=False)
class Demonstration:
    """One solved situation.

    Attributes
    ----------
    situation : the subject and its disability weights
    human_w : (nw_H,) CP weights of the human assistance prediction
    robot_w : (nw_R,) CP weights of the robot controller
    human_qw : (n_basis_H * 5,) human joint angles projected on the human basis (eq. 12)
    robot_qw : (n_basis_R * 5,) robot joint angles projected on the robot basis (eq. 12)
    cost : c_d, the emulation cost of its human motion when known without a replay (a predicted
        demonstration: the predictor's estimate of the cost of a solved motion, ``pinsts.predictors``;
        not stored in library files); None: ``Neighbour.cost`` replays the weights
    human_u : (T, 7) its human solution refined over full-rate controls (``pinsts.refine``: Crocoddyl's
        controls, the torques beyond the gravity feed-forward and the force), the warm start of a
        refinement that learns from it; None where the library was made without refinement
    """

    situation: Situation
    human_w: np.ndarray
    robot_w: np.ndarray
    human_qw: np.ndarray
    robot_qw: np.ndarray
    cost: float | None = None
    human_u: np.ndarray | None = None


DEMO_ARRAYS = ("human_w", "robot_w", "human_qw", "robot_qw")  # what a demonstration holds besides its situation
REFINED_ARRAYS = ("human_u",)  # and what a library made with refinement holds too


def situation_vector(s: Situation) -> np.ndarray:
    """(5,) [mass, height, R_ankle, R_knee, R_hip]."""
    return np.array([s.mass, s.height, *s.weights])
