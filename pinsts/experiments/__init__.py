"""The paper's experiments (Section IV, Table II, Fig. 2; docs/design.md, Conventions: experiments).

- ``design``: the demonstration and test situations of Experiments 1 and 2 (seeded draws).
- ``records``: the files: test records (``results.jsonl``), the folder's config, the library journal.
- ``run``: building a library, running an experiment into a folder, several seeds.
- ``lock``: one writer per output folder or library journal.
- ``report``: statistics, Table II (markdown, csv), Fig. 2, the files of a finished folder.

The submodules import one way: design <- records <- report <- run (``lock`` imports none of them).
This package re-exports the names the rest of the repository imports from ``pinsts.experiments``.
"""

from .design import (
    HEIGHT_LEVELS,
    MASS_LEVELS,
    R_LEVELS,
    demo_situations,
    distinct_situations,
    test_situations,
)
from .records import (
    JOURNAL,
    PROBLEMS,
    RECORD_TYPES,
    SHARED,
    journal_path,
    read_journal,
    read_results,
)
from .records import _config as _config  # private names the tests import from here
from .records import _sort_by_test as _sort_by_test
from .report import (
    FIG2_ITERATION,
    LABELS,
    TITLES,
    draw_fig2,
    normalised_cost_curves,
    problem_record,
    problems_of,
    seed_statistics,
    seeds_markdown,
    statistics,
    table2_csv,
    table2_markdown,
    write_outputs,
)
from ..methods import METHODS
from .run import build_library, run_experiment, run_seeds, seed_folder
from .run import _run_test as _run_test

__all__ = [
    "FIG2_ITERATION",
    "HEIGHT_LEVELS",
    "JOURNAL",
    "LABELS",
    "MASS_LEVELS",
    "METHODS",
    "PROBLEMS",
    "RECORD_TYPES",
    "R_LEVELS",
    "SHARED",
    "TITLES",
    "build_library",
    "demo_situations",
    "distinct_situations",
    "draw_fig2",
    "journal_path",
    "normalised_cost_curves",
    "problem_record",
    "problems_of",
    "read_journal",
    "read_results",
    "run_experiment",
    "run_seeds",
    "seed_folder",
    "seed_statistics",
    "seeds_markdown",
    "statistics",
    "table2_csv",
    "table2_markdown",
    "test_situations",
    "write_outputs",
]
