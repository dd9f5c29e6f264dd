"""The reference URDFs committed in ``models/urdf/``: the paper's 80 kg / 1.8 m human and the robot.

``python -m pinsts.reference_models [FOLDER]`` rewrites them (default ``models/urdf``) and prints a
short summary of each model as Pinocchio loads it.
"""

from __future__ import annotations

import os
import sys

import numpy as np
import pinocchio as pin

from .anthropometry import REFERENCE_HEIGHT, REFERENCE_MASS
from .urdf import urdf_string, write_urdf

REFERENCE_MODELS = {
    "human.urdf": ("human", REFERENCE_MASS, REFERENCE_HEIGHT),
    "robot.urdf": ("robot", REFERENCE_MASS, REFERENCE_HEIGHT),
}


def reference_urdf(name: str) -> str:
    """The URDF XML that ``models/urdf/<name>`` must hold."""
    return urdf_string(*REFERENCE_MODELS[name])


def summary(xml: str) -> str:
    """A few lines describing a URDF as Pinocchio loads it: joints, limits, masses."""
    model = pin.buildModelFromXML(xml)
    lines = [f"{model.name}: {model.njoints - 1} joints, nq={model.nq}, nv={model.nv}"]
    for j in range(1, model.njoints):
        lo, hi = np.degrees(model.lowerPositionLimit[j - 1]), np.degrees(model.upperPositionLimit[j - 1])
        body = model.inertias[j]
        lines.append(f"  {model.names[j]:<9} [{lo:7.1f}, {hi:6.1f}] deg   next segment {body.mass:6.2f} kg")
    total = pin.computeTotalMass(model) + model.inertias[0].mass
    lines.append(f"  total modelled mass {total:.2f} kg (Table I sums to 0.9136 of the body mass)")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    folder = argv[0] if argv else os.path.join("models", "urdf")
    os.makedirs(folder, exist_ok=True)
    for name in REFERENCE_MODELS:
        path = write_urdf(os.path.join(folder, name), *REFERENCE_MODELS[name])
        print(f"wrote {path}")
        print(summary(reference_urdf(name)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
