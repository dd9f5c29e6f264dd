"""Reuse demonstrations twice: a warm start and an imitation term (paper Sections III-C, III-D).

The shipped Experiment 2 library holds 15 solved standard problems (situations drawn from the paper's
levels of mass, height and disability R). For a new person one demonstration gives the warm start (its
CP weights, retargeted to this body) and the joint angles to imitate (eq. 9, projected on the basis,
eq. 12), with the human's weight ``lambda = kappa c_d`` relative to the neighbour's own cost. The paper
takes the nearest (1-NN); by default pinsts takes, of the library's demonstrations, the one whose warm
start costs least on this person's problem (one rollout each, ``plan.choose_neighbour``). The same plan
is made with ``std`` (cold starts), ``combined`` both ways, then with a predictor of our own: anything
with ``fit(situations, demos)`` and ``predict(situation)`` slots in.

    python examples/03_demonstrations.py [--mass 75] [--height 1.75] [--weights 10,300,30]
"""

from __future__ import annotations

import argparse

import numpy as np

from pinsts.library import default_library, load_library
from pinsts.plan import Method, plan
from pinsts.situation import Situation


class NearestBody:
    """A predictor of our own: the demonstration nearest in body (mass [kg] and height [m], each scaled
    by its spread), log R counted a tenth as much; the paper's metric weighs them alike. For the
    default person it picks a worse teacher than the 1-NN: the disability matters more than the body."""

    def fit(self, situations, demos) -> NearestBody:
        S = np.array([[s.mass, s.height, *np.log10(s.weights)] for s in situations])
        self.scale_ = np.maximum(S.std(axis=0), 1e-12) * np.array([1, 1, 10, 10, 10])
        self.S_, self.demos_ = S / self.scale_, list(demos)
        return self

    def predict(self, situation: Situation):
        x = np.array([situation.mass, situation.height, *np.log10(situation.weights)]) / self.scale_
        return self.demos_[int(np.argmin(np.linalg.norm(self.S_ - x, axis=1)))]


def report(label: str, p) -> None:
    h, r = p.human, p.robot
    lam = "" if p.lambda_human is None else f", lambda_H = {p.lambda_human:.1f}"
    print(
        f"{label:<22} human {h.iterations:3d} iterations, cost {h.cost:8.3f} | "
        f"robot {r.iterations:3d} iterations, cost {r.cost:8.3f} | {h.time_s + r.time_s:.2f} s{lam}"
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mass", type=float, default=75.0, help="body mass [kg]")
    parser.add_argument("--height", type=float, default=1.75, help="body height [m]")
    parser.add_argument("--weights", default="10,300,30", help="R = ankle,knee,hip torque weights")
    args = parser.parse_args()
    person = Situation(args.mass, args.height, tuple(float(r) for r in args.weights.split(",")))

    library = load_library(default_library(person))  # Experiment 2's, for any body but 80 kg, 1.8 m
    nn = library.predictor()  # the paper's 1-NN with the library's metric
    demo = nn.predict(person)
    d = demo.situation
    print(f"person: {person.mass:g} kg, {person.height:g} m, R = {person.weights}")
    print(f"nearest of {len(library.demos)} demonstrations ({nn.metric} metric): ", end="")
    print(f"{d.mass:g} kg, {d.height:g} m, R = {d.weights}")

    report("std (cold starts)", plan(person, "std"))
    report("combined, 1-NN", plan(person, Method("combined", candidates=1), nn))
    chosen = plan(person, "combined", nn)  # the cheapest warm start of the library's demonstrations
    d = chosen.demo.situation
    print(f"cheapest warm start: {d.mass:g} kg, {d.height:g} m, R = {d.weights}")
    report("combined, cheapest", chosen)
    report("imitation only", plan(person, Method("imitation"), nn))

    ours = NearestBody().fit([x.situation for x in library.demos], library.demos)
    d = ours.predict(person).situation
    print(f"our predictor's pick: {d.mass:g} kg, {d.height:g} m, R = {d.weights}")
    report("combined, NearestBody", plan(person, "combined", ours))  # predict only: its one pick


if __name__ == "__main__":
    main()
