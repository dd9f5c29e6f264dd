"""``pinsts plot`` and ``pinsts export`` on a plan (issue 35, part 3): the figure's curves are the
solution's arrays in the units it claims (deg, N m/kg, % of m g) with the URDF limits drawn, the PNG is
written and not blank, the CSV files read back to the solution's arrays, the OpenSim ``.mot``/``.sto``
headers and columns parse, the replay page carries the curves, and bad input ends in one line, exit 2.

The plan is a real one (80 kg, 1.8 m, R = (1, 10, 100), ``std``: a fraction of a second); the command
line runs are started together."""

from __future__ import annotations

import base64
import csv
import io
import json
import os
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli

from pinsts import exports
from pinsts.errors import PinstsError
from pinsts.models import human, make_agent
from pinsts.solution import ROBOT_FIELDS, load, save
from pinsts.viz import curves

G = 9.81  # m/s^2


@pytest.fixture(scope="module")
def solution_file(tmp_path_factory):
    from pinsts.plan import Method, plan
    from pinsts.situation import Situation

    p = plan(Situation(80.0, 1.8, (1.0, 10.0, 100.0)), Method("std"))
    assert p.outcome.ok, p.outcome.reasons
    return save(tmp_path_factory.mktemp("plan") / "solution.npz", p.to_solution())


@pytest.fixture(scope="module")
def solution(solution_file):
    return load(solution_file)


@pytest.fixture(scope="module")
def human_only(solution):
    return replace(solution, **dict.fromkeys(ROBOT_FIELDS))


# -- the command line, every case at once


def _bad_cases(root, solution_file) -> dict:
    """{case: (args, the output path that must not appear)}: bad input of both commands."""
    text = root / "notes.txt"
    text.write_text("not a solution\n")
    foreign = root / "foreign.npz"
    np.savez(foreign, q=np.zeros((3, 5)))
    busy = root / "busy"
    busy.mkdir()
    (busy / "mine.txt").write_text("a file pinsts did not write\n")
    sol = str(solution_file)
    return {
        "plot missing file": (
            ["plot", str(root / "nope.npz"), "--output", str(root / "a.png")],
            root / "a.png",
        ),
        "plot text file": (["plot", str(text), "--output", str(root / "b.png")], root / "b.png"),
        "plot foreign npz": (["plot", str(foreign), "--output", str(root / "c.png")], root / "c.png"),
        "plot unknown extension": (["plot", sol, "--output", str(root / "d.jpg")], root / "d.jpg"),
        "plot missing folder": (["plot", sol, "--output", str(root / "no" / "e.png")], root / "no"),
        "plot dpi 0": (["plot", sol, "--output", str(root / "k.png"), "--dpi", "0"], root / "k.png"),
        "export missing file": (
            ["export", str(root / "nope.npz"), "--format", "csv", "--output", str(root / "f")],
            root / "f",
        ),
        "export text file": (
            ["export", str(text), "--format", "csv", "--output", str(root / "g")],
            root / "g",
        ),
        "export foreign npz": (
            ["export", str(foreign), "--format", "opensim", "--output", str(root / "h")],
            root / "h",
        ),
        "export unknown format": (
            ["export", sol, "--format", "xlsx", "--output", str(root / "i")],
            root / "i",
        ),
        "export missing folder": (
            ["export", sol, "--format", "csv", "--output", str(root / "no" / "j")],
            root / "no",
        ),
        "export onto a file": (["export", sol, "--format", "csv", "--output", str(text)], None),
        "export onto a foreign folder": (
            ["export", sol, "--format", "csv", "--output", str(busy)],
            busy / "knots.csv",
        ),
    }


@pytest.fixture(scope="module")
def plot_run(solution_file, tmp_path_factory):
    """``pinsts plot`` in its own process: (its output, exit status, stdout, stderr)."""
    output = tmp_path_factory.mktemp("cli") / "plan.png"
    run = run_cli("plot", str(solution_file), "--output", str(output), "--json", timeout=300)
    return output, run.returncode, run.stdout, run.stderr


def _main(args: list[str], capsys) -> tuple[int, str, str]:
    """``pinsts ARGS`` through ``cli.main`` in this process (argparse's usage errors exit): (exit status,
    stdout, stderr)."""
    from pinsts.cli import main

    try:
        code = main(args)
    except SystemExit as e:
        code = e.code
    out, err = capsys.readouterr()
    return code, out, err


def _non_blank(png) -> np.ndarray:
    """The image's RGB pixels [0, 1], asserting it is more than a blank page."""
    import matplotlib.image

    rgb = matplotlib.image.imread(png)[..., :3]
    drawn = np.any(rgb < 0.9, axis=-1)  # not white
    assert 0.02 < drawn.mean() < 0.6, f"{100 * drawn.mean():.1f}% of the pixels are drawn"
    assert rgb.std() > 0.05
    return rgb


def test_cli_plot_writes_a_non_blank_png(plot_run):
    output, code, stdout, stderr = plot_run
    assert code == 0, stderr
    summary = json.loads(stdout)
    assert summary["output"] == str(output) and summary["robot"] is True
    assert os.listdir(output.parent) == ["plan.png"]  # no temporary left
    rgb = _non_blank(output)
    assert rgb.shape[1] == 5 * 3 * curves.DPI  # one 3-inch column per joint
    # the agents' colours are there: the person's blue and the robot's orange
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    assert ((b - r > 0.3) & (b > 0.6)).sum() > 500
    assert ((r - b > 0.4) & (g > 0.35) & (g < 0.75)).sum() > 500


def _span(patch) -> tuple[float, float]:
    """The y-interval (data units) an ``axhspan`` covers (a Rectangle or, in older matplotlib, a Polygon)."""
    ys = patch.get_patch_transform().transform(patch.get_path().vertices)[:, 1]
    return float(ys.min()), float(ys.max())


def test_the_curves_are_the_solution_in_deg_n_m_per_kg_and_percent_of_body_weight(solution):
    fig = curves.figure(solution)
    axes = fig.axes
    assert len(axes) == 4 * 5 + 1
    m = solution.mass
    assert curves.G == pytest.approx(np.linalg.norm(human(m, solution.height).model.gravity.linear))
    human_model = human(m, solution.height).model
    robot_model = make_agent("robot", 80.0, 1.8).model
    for j in range(5):
        # row 1: the person's angles [deg], predicted and executed, the URDF range shaded beyond it
        predicted, executed = axes[j].lines[:2]
        np.testing.assert_allclose(predicted.get_ydata(), np.degrees(solution.human_q[:, j]), rtol=1e-12)
        np.testing.assert_allclose(
            executed.get_ydata(), np.degrees(solution.executed_human_q[:, j]), rtol=1e-12
        )
        np.testing.assert_allclose(predicted.get_xdata(), solution.time)
        spans = sorted(_span(p) for p in axes[j].patches)
        lower, upper = (
            np.degrees(human_model.lowerPositionLimit[j]),
            np.degrees(human_model.upperPositionLimit[j]),
        )
        assert spans[0][1] == pytest.approx(lower) and spans[1][0] == pytest.approx(upper)
        assert axes[j].get_title().startswith(human_model.names[j + 1])
        # row 2: the robot's angles
        np.testing.assert_allclose(
            axes[5 + j].lines[0].get_ydata(), np.degrees(solution.robot_q[:, j]), rtol=1e-12
        )
        # row 3: the person's torques per kg, held over each step, the effort limit / m shaded beyond it
        tau = axes[10 + j].lines[0]
        assert tau.get_drawstyle() == "steps-post"
        np.testing.assert_allclose(tau.get_ydata()[:-1], solution.human_tau[:, j] / m, rtol=1e-12)
        spans = sorted(_span(p) for p in axes[10 + j].patches)
        assert spans[1][0] == pytest.approx(human_model.effortLimit[j] / m)
        assert spans[0][1] == pytest.approx(-human_model.effortLimit[j] / m)
        # row 4: the robot's torques per kg of the person, its limit / m, the peak's share in the title
        tau_r = axes[15 + j].lines[0].get_ydata()[:-1]
        np.testing.assert_allclose(tau_r, solution.robot_tau[:, j] / m, rtol=1e-12)
        limit = robot_model.effortLimit[j] / m
        assert sorted(_span(p) for p in axes[15 + j].patches)[1][0] == pytest.approx(limit)
        peak = 100 * np.abs(solution.robot_tau[:, j]).max() / robot_model.effortLimit[j]
        assert f"(peak {peak:.0f}%)" in axes[15 + j].get_title()
    # row 5: F* and F' in % of m g, x and z
    force = [line for line in axes[20].lines if len(line.get_ydata()) > 2]
    weight = m * G
    for line, F in zip(force, (solution.force, solution.force, solution.robot_force, solution.robot_force)):
        k = 0 if line.get_label().endswith(", x") else 1
        np.testing.assert_allclose(line.get_ydata()[:-1], 100 * F[:, k] / weight, rtol=1e-12)
    assert [line.get_label() for line in force] == [
        "F* predicted, x",
        "F* predicted, z",
        "F' robot problem, x",
        "F' robot problem, z",
    ]


def test_a_human_only_solution_draws_the_person_and_f_star(human_only, tmp_path):
    fig = curves.figure(human_only)
    assert len(fig.axes) == 2 * 5 + 1
    assert [line.get_label() for line in fig.axes[-1].lines if len(line.get_ydata()) > 2] == [
        "F* predicted, x",
        "F* predicted, z",
    ]
    _non_blank(curves.plot_solution(human_only, tmp_path / "human.png"))
    assert sorted(os.listdir(tmp_path)) == ["human.png"]


# -- CSV


def read_csv_folder(folder) -> dict[str, dict[str, np.ndarray]]:
    """{file: {header: column}} of every CSV file of ``folder``."""
    out = {}
    for name in sorted(os.listdir(folder)):
        if name.endswith(".csv"):
            with open(os.path.join(folder, name), newline="") as f:
                rows = list(csv.reader(f))
            columns = np.array(rows[1:], dtype=float).T
            out[name] = dict(zip(rows[0], columns))
    return out


def arrays_from_csv(tables: dict) -> dict[str, np.ndarray]:
    """The solution's arrays rebuilt from the CSV columns ``<field>_<name> [unit]`` in header order
    (``time`` apart: the knots' and the steps')."""
    fields = {}
    for name, table in tables.items():
        for header, column in table.items():
            if header == "time [s]":
                continue
            match = re.fullmatch(
                r"(.+?)(?:_(ankle|knee|hip|shoulder|elbow|torso|x|z|\d\d))? \[(.+)\]", header
            )
            assert match, f"{name}: header {header!r} is not 'name [unit]'"
            field = match.group(1)
            if name == "constants.csv" and field.startswith("weights_"):
                field = "weights"
            fields.setdefault(field, []).append(column)
    out = {}
    for field, columns in fields.items():
        a = np.column_stack(columns)
        out[field] = a.ravel() if field in ("weights", "mass", "height") else a
    out["robot_base"] = out["robot_base"].reshape(4, 4)
    out["time_steps"] = tables["steps.csv"]["time [s]"]
    out["time"] = tables["knots.csv"]["time [s]"]
    return out


UNITS = {"q": "rad", "v": "rad/s", "tau": "N m", "force": "N"}


def test_cli_csv_round_trips_the_solution_with_units_in_the_header(solution_file, solution, tmp_path, capsys):
    out = tmp_path / "csv"
    code, stdout, stderr = _main(
        ["export", str(solution_file), "--format", "csv", "--output", str(out), "--json"], capsys
    )
    assert code == 0, stderr
    assert json.loads(stdout)["files"] == [str(out / n) for n in exports.CSV_FILES]
    assert sorted(os.listdir(out)) == sorted(exports.CSV_FILES)
    assert os.listdir(tmp_path) == ["csv"]  # no temporary folder left
    tables = read_csv_folder(out)
    arrays = arrays_from_csv(tables)
    for field in ("human_q", "human_v", "human_tau", "force", *ROBOT_FIELDS):
        want = np.asarray(getattr(solution, field))
        got = arrays[field]
        assert got.shape == want.shape, field
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9, err_msg=field)
    np.testing.assert_allclose(arrays["time"], solution.time, rtol=0, atol=1e-9)
    np.testing.assert_allclose(arrays["time_steps"], solution.time[:-1], rtol=0, atol=1e-9)
    assert float(arrays["mass"][0]) == solution.mass and float(arrays["height"][0]) == solution.height
    np.testing.assert_array_equal(arrays["weights"], solution.weights)
    # every header says its unit; the joints are the URDF's, in its order
    knots = list(tables["knots.csv"])
    assert knots[:6] == [
        "time [s]",
        *(f"human_q_{n} [rad]" for n in ("ankle", "knee", "hip", "shoulder", "elbow")),
    ]
    for header in [*knots, *tables["steps.csv"]]:
        kind = header.split(" [")[0].rsplit("_", 1)[0].removeprefix("executed_").removeprefix("human_")
        kind = kind.removeprefix("robot_")
        if kind in UNITS:
            assert header.endswith(f"[{UNITS[kind]}]"), header
    assert json.loads((out / "meta.json").read_text())["dt"] == solution.meta["dt"]


def test_csv_of_a_human_only_solution_and_exact_repr(human_only, tmp_path):
    paths = exports.export_csv(human_only, tmp_path / "out")
    assert [os.path.basename(p) for p in paths] == list(exports.CSV_FILES)
    tables = read_csv_folder(tmp_path / "out")
    assert not any(h.startswith(("robot", "executed")) for t in tables.values() for h in t)
    # repr: the very doubles, not merely within 1e-9
    np.testing.assert_array_equal(tables["knots.csv"]["human_q_knee [rad]"], human_only.human_q[:, 1])
    np.testing.assert_array_equal(tables["steps.csv"]["force_z [N]"], human_only.force[:, 1])


# -- OpenSim


def read_storage(path) -> tuple[dict, list[str], np.ndarray]:
    """An OpenSim Storage file (.mot, .sto): (header {key: value, 'name': first line}, column names,
    (rows, columns) data), checking the header's counts against the data."""
    lines = Path(path).read_text().splitlines()
    end = lines.index("endheader")
    header = {"name": lines[0]}
    for line in lines[1:end]:
        key, _, value = line.partition("=")
        header[key] = value
    columns = lines[end + 1].split("\t")
    data = np.array([line.split("\t") for line in lines[end + 2 :]], dtype=float)
    assert header["version"] == "1"
    assert int(header["nRows"]) == data.shape[0], path
    assert int(header["nColumns"]) == data.shape[1] == len(columns), path
    assert columns[0] == "time"
    return header, columns, data


def test_cli_opensim_mot_and_sto_parse_with_joint_names_and_units(solution_file, solution, tmp_path, capsys):
    folder = tmp_path / "opensim"
    code, stdout, stderr = _main(
        ["export", str(solution_file), "--format", "opensim", "--output", str(folder)], capsys
    )
    assert code == 0, stderr
    assert stdout.startswith(f"wrote {folder}")
    assert sorted(os.listdir(folder)) == sorted(exports.OPENSIM_FILES)
    human_names = [human(solution.mass, solution.height).model.names[j] for j in range(1, 6)]
    robot_names = [make_agent("robot", 80.0, 1.8).model.names[j] for j in range(1, 6)]
    for agent, q, names in (
        ("human", solution.human_q, human_names),
        ("executed_human", solution.executed_human_q, human_names),
        ("robot", solution.robot_q, robot_names),
    ):
        header, columns, data = read_storage(folder / f"{agent}.mot")
        assert header["name"] == agent and header["inDegrees"] == "yes"
        assert columns[1:] == names
        np.testing.assert_allclose(data[:, 0], solution.time, atol=1e-12)
        np.testing.assert_allclose(np.radians(data[:, 1:]), q, atol=1e-9)
    for agent, tau, names in (
        ("human", solution.human_tau, human_names),
        ("executed_human", solution.executed_human_tau, human_names),
        ("robot", solution.robot_tau, robot_names),
    ):
        header, columns, data = read_storage(folder / f"{agent}_torques.sto")
        assert header["inDegrees"] == "no"
        assert columns[1:] == [f"{n}_moment" for n in names]
        np.testing.assert_allclose(data[:, 0], solution.time[:-1], atol=1e-12)
        np.testing.assert_allclose(data[:, 1:], tau, atol=1e-9)
    header, columns, data = read_storage(folder / "hand_forces.sto")
    assert header["inDegrees"] == "no" and len(columns) == 7
    by_name = dict(zip(columns, data.T))
    # OpenSim's y is up: pinsts' z; its z (to the right) is pinsts' -y, 0 in the plane
    np.testing.assert_allclose(by_name["predicted_hand_force_vx"], solution.force[:, 0], atol=1e-9)
    np.testing.assert_allclose(by_name["predicted_hand_force_vy"], solution.force[:, 1], atol=1e-9)
    np.testing.assert_allclose(by_name["robot_hand_force_vy"], solution.robot_force[:, 1], atol=1e-9)
    assert not np.any(by_name["robot_hand_force_vz"])


# -- the folder, all or nothing


def test_an_export_replaces_an_earlier_one_and_a_failure_leaves_nothing(solution, tmp_path, monkeypatch):
    out = tmp_path / "out"
    exports.export_csv(solution, out)
    exports.export_opensim(solution, out)  # an earlier export's folder: replaced whole
    assert sorted(os.listdir(out)) == sorted(exports.OPENSIM_FILES)
    assert sorted(os.listdir(tmp_path)) == ["out"]  # no temporary folder left

    real_open = open

    def full_disk(path, *args, **kwargs):
        if str(path).endswith("steps.csv"):
            raise OSError(28, "No space left on device")
        return real_open(path, *args, **kwargs)

    monkeypatch.setattr("builtins.open", full_disk)
    with pytest.raises(PinstsError, match="No space left on device"):
        exports.export_csv(solution, out)
    monkeypatch.setattr("builtins.open", real_open)
    assert sorted(os.listdir(out)) == sorted(exports.OPENSIM_FILES)  # the earlier export kept whole
    assert sorted(os.listdir(tmp_path)) == ["out"]
    with pytest.raises(PinstsError, match="does not write"):
        exports.export_csv(solution, tmp_path)  # a folder holding other files: refused, untouched
    assert sorted(os.listdir(tmp_path)) == ["out"]


def test_bad_input_is_one_line_exit_2_and_nothing_written(solution_file, tmp_path, capsys):
    bad = _bad_cases(tmp_path, solution_file)
    before = {"notes.txt", "foreign.npz", "busy"}
    errors = {}
    for name, (args, must_not_exist) in bad.items():
        code, stdout, stderr = _main(args, capsys)
        lines = stderr.strip().splitlines()
        command = name.split()[0]
        assert code == 2, f"{name}: exit {code}, {stderr}"
        assert len(lines) == 1 and lines[0].startswith(f"pinsts {command}: error:"), f"{name}: {stderr}"
        assert "Traceback" not in stderr and not stdout
        if must_not_exist is not None:
            assert not os.path.exists(must_not_exist), name
        errors[name] = lines[0]
    assert set(os.listdir(tmp_path)) == before
    assert os.listdir(tmp_path / "busy") == ["mine.txt"]
    assert "invalid choice" in errors["export unknown format"] and "xlsx" in errors["export unknown format"]
    assert "extension" in errors["plot unknown extension"]
    assert "does not write" in errors["export onto a foreign folder"]
    assert "no such solution file" in errors["plot missing file"]


# -- the replay page's panel


def test_replay_page_carries_the_curves_panel(solution_file, tmp_path):
    from pinsts import viz

    page = viz.write_html(solution_file, tmp_path / "replay.html")
    html = Path(page).read_text(encoding="utf-8")
    (panel,) = re.findall(rf'<div id="{curves.PANEL_ID}".*?</div>', html, re.DOTALL)
    assert html.index(panel) > html.index('id="meshcat-pane"')  # below the scene
    assert html.rstrip().endswith("</html>")
    (png,) = re.findall(r'src="data:image/png;base64,([A-Za-z0-9+/=]+)"', panel)
    rgb = _non_blank(io.BytesIO(base64.b64decode(png)))
    assert rgb.shape[1] == 5 * 3 * curves.PANEL_DPI
    assert sorted(os.listdir(tmp_path)) == ["replay.html"]
