"""`pinsts demos` and `pinsts experiment`: bad input gives one line, a non-zero exit and no output."""

from __future__ import annotations

import pytest
from helpers import run_cli

BAD = {
    "demos, unknown experiment": ["demos", "--experiment", "3", "--output", "{tmp}/d.npz"],
    "demos, zero count": ["demos", "--experiment", "1", "--count", "0", "--output", "{tmp}/d.npz"],
    "demos, more than the levels allow": ["demos", "--experiment", "1", "--count", "126", "--output", "{tmp}/d.npz"],
    "demos, missing folder": ["demos", "--experiment", "1", "--output", "{tmp}/no/such/d.npz"],
    "experiment, too many demos": ["experiment", "--experiment", "1", "--demos", "126", "--output", "{tmp}/e"],
    "experiment, zero tests": ["experiment", "--experiment", "1", "--tests", "0", "--output", "{tmp}/e"],
    "experiment, bad workers": ["experiment", "--experiment", "1", "--workers", "x", "--output", "{tmp}/e"],
    "experiment, corrupted library": ["experiment", "--experiment", "1", "--library", "{tmp}/bad.npz", "--output", "{tmp}/e"],
    "experiment, output is a file": ["experiment", "--experiment", "1", "--output", "{tmp}/bad.npz"],
    "experiment, negative kappa": ["experiment", "--experiment", "1", "--kappa=-1", "--output", "{tmp}/e"],
    "demos, scheduler without a port": ["demos", "--experiment", "1", "--scheduler", "tcp://host", "--output", "{tmp}/d.npz"],
    "experiment, scheduler port 0": ["experiment", "--experiment", "1", "--scheduler", "host:0", "--output", "{tmp}/e"],
}


@pytest.mark.parametrize("label", sorted(BAD))
def test_bad_input_is_one_line(tmp_path, label):
    (tmp_path / "bad.npz").write_bytes(b"garbage")
    before = sorted(p.name for p in tmp_path.rglob("*"))
    args = [a.format(tmp=tmp_path) for a in BAD[label]]
    run = run_cli(*args, timeout=120)
    assert run.returncode != 0, label
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in run.stderr, (label, run.stderr)
    assert sorted(p.name for p in tmp_path.rglob("*")) == before, label


def test_experiment_runs_end_to_end_and_reports_spec_statistics(tmp_path):
    import json

    from pinsts.library import SHIPPED

    out = tmp_path / "e"
    args = ["experiment", "--experiment", "1", "--tests", "1", "--library", SHIPPED[1], "--kappa", "0.2"]
    run = run_cli(*args, "--json", "--output", str(out), timeout=600)
    assert run.returncode == 0, run.stderr
    summary = json.loads(run.stdout)  # docs/file-formats.md: the statistics per problem and method
    for problem in ("human", "robot"):
        assert set(summary[problem]) == {"std", "warm", "imitation", "combined", "robust"}
        keys = {"iterations", "iterations_std", "time_s", "time_s_std", "converged", "cost_ratio"}
        assert all(keys <= set(stats) for stats in summary[problem].values())
        assert summary[problem]["std"]["cost_ratio"] == 1.0
    for name in ("table2.md", "table2.csv", "fig2.png", "results.jsonl"):
        assert (out / name).stat().st_size > 0, name
    config = json.loads((out / "config.json").read_text())
    assert config["imitation"] == {"kappa_human": 0.2, "lambda_robot": 1.0}
    (record,) = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert record["test"] == 0 and set(record["methods"]) == {"std", "warm", "imitation", "combined", "robust"}
    # robust: raced against std's cold start, never more iterations than std on the same problem
    robust, std = record["methods"]["robust"]["human"], record["methods"]["std"]["human"]
    assert robust["iterations"] <= std["iterations"] and robust["race"]["kept"] in ("cold", "memory")
    assert record["shared_robot"]["robust"]["iterations"] <= record["shared_robot"]["std"]["iterations"]
    # one test: each statistic is that test's own figure, its deviation zero
    for problem in ("human", "robot"):
        std_cost = record["methods"]["std"][problem]["cost"]
        for method, stats in summary[problem].items():
            r = record["methods"][method][problem]
            assert stats["iterations"] == r["iterations"] and stats["iterations_std"] == 0.0
            assert stats["time_s"] == pytest.approx(r["time_s"]) and stats["converged"] == float(r["converged"])
            assert stats["cost_ratio"] == pytest.approx(r["cost"] / std_cost, rel=1e-12)
            assert len(r["costs"]) == r["iterations"] + 1 and r["costs"][-1] == r["cost"]
    # rerun without --json on the finished folder: nothing is solved again, the table is printed
    again = run_cli(*args, "--output", str(out), timeout=600)
    assert again.returncode == 0 and "Traceback" not in again.stderr, again.stderr
    assert "| Combined |" in again.stdout and "| Robust" in again.stdout and (out / "results.jsonl").read_text().count("\n") == 1, again.stdout
