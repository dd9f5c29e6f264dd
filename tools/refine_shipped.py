"""Add the refined human solutions to the shipped libraries (``pinsts/data/demos_exp{1,2}.npz``), their
other arrays kept byte for byte, so that ``pinsts solve --refine`` learns from them by default and the
paper's methods learn from exactly the same demonstrations as before.

    python tools/refine_shipped.py [--workers 2]

A new shipped library made from scratch is ``pinsts demos --experiment E --refine --output FILE``.
"""

from __future__ import annotations

import argparse

import numpy as np

from pinsts.experiments.run import refine_library
from pinsts.library import SHIPPED, load_library, save_library


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--workers", type=int, default=None)
    a = p.parse_args(argv)
    for experiment, path in SHIPPED.items():
        library = load_library(path)
        refined = refine_library(library, workers=a.workers)
        save_library(path, refined)
        again = load_library(path)
        for old, new in zip(library.demos, again.demos):
            assert all(np.array_equal(getattr(old, k), getattr(new, k)) for k in ("human_w", "robot_w", "human_qw", "robot_qw"))
        print(f"{path}: {len(again.demos)} demonstrations, refined solutions added")


if __name__ == "__main__":
    main()
