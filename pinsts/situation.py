"""Who stands up: the ``Situation`` a plan is made for, and the range it is planned in.

Its own module (ours): the demonstrations (``demonstration``, ``library``), the solution file (``solution``) and the
experiments name situations without building any problem (``tasks``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .anthropometry import check_subject
from .errors import PinstsError

# The documented planning range (a Situation outside it is refused): the experiments' ranges (paper
# Section IV), where the demonstrations lie and the plans were measured (docs/design.md, "Robust
# planning"); Table I's proportions are an adult's. URDFs can be made for a wider range.
PLANNING_MASS = (60.0, 100.0)  # [kg]
PLANNING_HEIGHT = (1.6, 2.0)  # [m]
PLANNING_R = (1.0, 1e4)  # each disability weight, 1 = healthy


@dataclass(frozen=True)
class Situation:
    """Who stands up: mass [kg], height [m], disability weights R = (ankle, knee, hip), within the
    planning range (``PLANNING_MASS``, ``PLANNING_HEIGHT``, ``PLANNING_R``)."""

    mass: float
    height: float
    weights: tuple[float, float, float]

    def __post_init__(self):
        check_subject(self.mass, self.height)
        for name, value, (lo, hi), unit in (
            ("mass", self.mass, PLANNING_MASS, "kg"),
            ("height", self.height, PLANNING_HEIGHT, "m"),
        ):
            if not lo <= value <= hi:
                raise PinstsError(f"{name} must be within [{lo:g}, {hi:g}] {unit} to plan, got {value:g}")
        R = tuple(float(r) for r in self.weights)
        if len(R) != 3 or not all(np.isfinite(r) and r > 0 for r in R):
            raise PinstsError(
                f"weights must be three positive finite numbers (ankle, knee, hip), got {self.weights}"
            )
        lo, hi = PLANNING_R
        if not all(lo <= r <= hi for r in R):
            raise PinstsError(
                f"weights must be within [{lo:g}, {hi:g}] to plan (1 = healthy), got {self.weights}"
            )
        object.__setattr__(self, "weights", R)
