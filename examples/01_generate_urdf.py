"""Generate a human URDF for one subject and look at it through Pinocchio.

Paper, Section III-A (Dynamical modeling) and Table I: the human is a planar five-link chain (foot fixed
on the ground, then shank, thigh, trunk, upper arm, forearm), every joint revolute about y. Segment
lengths are ``L_ratio * h``, masses ``M_ratio * m`` (doubled but for the trunk: two legs, two arms), CoMs
at ``CoM_ratio`` of the segment, and Table I's inertias, which fit an 80 kg / 1.8 m subject, are scaled by
``(m / 80) (h / 1.8)^2``.

    python examples/01_generate_urdf.py [--mass 65] [--height 1.68] [--output out/human_65kg.urdf]
"""

from __future__ import annotations

import argparse
import os
import tempfile

import numpy as np
import pinocchio as pin

from pinsts.anthropometry import anthropometry
from pinsts.urdf import write_urdf


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mass", type=float, default=65.0, help="body mass [kg]")
    parser.add_argument("--height", type=float, default=1.68, help="body height [m]")
    parser.add_argument("--output", help="URDF file to write (default: a temporary folder)")
    args = parser.parse_args()

    # 1. Table I turned into segment parameters for this subject
    anthro = anthropometry(args.mass, args.height)

    # 2. The URDF, built and validated by yourdfpy, written atomically
    output = args.output or os.path.join(tempfile.mkdtemp(prefix="pinsts-"), "human.urdf")
    if os.path.dirname(output):
        os.makedirs(os.path.dirname(output), exist_ok=True)
    write_urdf(output, "human", args.mass, args.height)
    print(f"wrote {output}")

    # 3. Pinocchio loads it: five revolute joints; the foot (root link) is fixed to the world
    model = pin.buildModelFromUrdf(output)
    data = model.createData()
    print(f"{model.njoints - 1} joints: {', '.join(model.names[j] for j in range(1, model.njoints))}")
    print(f"{'segment':<10} {'length [m]':>10} {'mass [kg]':>10} {'CoM [m]':>8} {'I_y [kg m^2]':>13}")
    for seg in anthro.segments:
        print(f"{seg.name:<10} {seg.length:10.3f} {seg.mass:10.2f} {seg.com:8.3f} {seg.inertia:13.4f}")
    total = model.inertias[0].mass + pin.computeTotalMass(model)
    print(f"modelled mass {total:.2f} kg = 0.9136 x {args.mass:g} kg (Table I has no head and no hands)")

    # 4. The hand, where the robot's force acts: standing upright, then sitting (thigh horizontal, trunk
    #    upright, arms 60 deg forward); x is forward from the ankle, z up from the ground
    hand = model.getFrameId("hand")
    postures = {"standing": np.zeros(5), "sitting": np.radians([0.0, -90.0, 90.0, 60.0, 0.0])}
    for name, q in postures.items():
        pin.framesForwardKinematics(model, data, q)
        x, _, z = data.oMf[hand].translation
        print(f"hand {name:<8}: x = {x:+.3f} m, z = {z:.3f} m")


if __name__ == "__main__":
    main()
