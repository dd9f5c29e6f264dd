"""The meshcat replay: the HTML page in a real browser, the live server on loopback, bad files.

The solution here is synthetic (a kinematic sit-to-stand, the robot in a fixed pose), so these tests do
not depend on the solver.
"""

from __future__ import annotations

import base64
import json
import os
import re
import signal
import subprocess
import sys
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from helpers import run_cli

from pinsts import viz
from pinsts.errors import PinstsError
from pinsts.solution import Solution, save

T, DT = 50, 0.02


@pytest.fixture(scope="module")
def solution_file(tmp_path_factory):
    """Human from sitting to standing over T steps of DT, robot in a fixed reaching pose, 150-400 N."""
    from pinsts.models import robot

    s = np.linspace(0.0, 1.0, T + 1)
    s = 3 * s**2 - 2 * s**3
    sit, stand = np.radians([0, -90, 90, 100, -20]), np.radians([0, 0, 0, 90, 0])
    human_q = (1 - s)[:, None] * sit + s[:, None] * stand
    robot_q = np.tile(np.radians([0.0, 0.0, 0.0, 140.0, -30.0]), (T + 1, 1))
    bump = np.sin(np.pi * s[:-1])
    force = np.stack([50.0 + 50.0 * bump, 150.0 + 250.0 * bump], axis=1)
    sol = Solution(
        time=DT * np.arange(T + 1),
        human_q=human_q,
        human_v=np.gradient(human_q, DT, axis=0),
        human_tau=np.zeros((T, 5)),
        force=force,
        mass=80.0,
        height=1.8,
        weights=np.array([1.0, 10.0, 100.0]),
        meta={"method": "synthetic", "dt": DT},
        robot_q=robot_q,
        robot_v=np.zeros((T + 1, 5)),
        robot_tau=np.zeros((T, 5)),
        robot_force=force,
        robot_base=robot().base.homogeneous,
        executed_human_q=human_q,
        executed_human_v=np.gradient(human_q, DT, axis=0),
        executed_human_tau=np.zeros((T, 5)),
    )
    return Path(save(tmp_path_factory.mktemp("replay") / "solution.npz", sol))


def _cli(*args):
    return run_cli(*args, timeout=60)


def _commands(html: str) -> list[dict]:
    """The meshcat commands a static page replays (base64 msgpack in fetch("data:...") calls)."""
    import umsgpack

    blobs = re.findall(r'fetch\("data:application/octet-binary;base64,([A-Za-z0-9+/=]+)"\)', html)
    return [umsgpack.unpackb(base64.b64decode(b)) for b in blobs]


def _colour_masks(png: str) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of the human's blue and of the robot's orange, shaded (the red arrow is neither)."""
    import matplotlib.image

    rgb = matplotlib.image.imread(png)[..., :3].astype(float)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    blue = (b > 0.45) & (b - r > 0.25) & (b - g > 0.15)
    ratio = g / np.maximum(r, 1e-6)
    orange = (r > 0.6) & (r - b > 0.35) & (ratio > 0.3) & (ratio < 0.8)
    return blue, orange


@pytest.fixture(scope="module")
def html_file(solution_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("html") / "replay.html"
    run = _cli("replay", str(solution_file), "--html", str(out), "--json")
    assert run.returncode == 0, run.stderr
    assert json.loads(run.stdout)["html"] == str(out)
    return out


def test_html_is_self_contained_and_animated(html_file):
    assert sorted(os.listdir(html_file.parent)) == ["replay.html"]  # atomic: no temporary left
    html = html_file.read_text(encoding="utf-8")
    # offline: no script, link, image or fetch from the network (the only URLs left are XML namespaces)
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", html, re.IGNORECASE)
    urls = set(re.findall(r"https?://[^\s\"'<>)]+", html))
    assert urls <= {"http://www.w3.org/1999/xhtml", "http://www.w3.org/2000/svg"}, urls
    fetched = re.findall(r'fetch\("([a-z]+):', html)
    assert fetched and set(fetched) == {"data"}
    commands = _commands(html)
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    assert anim["options"]["play"] and anim["options"]["repetitions"] == float("inf")
    clips = {a["path"]: a["clip"] for a in anim["animations"]}
    shank = clips["/meshcat/pinsts/human/visuals/shank_0"]
    assert shank["fps"] == pytest.approx(1 / DT)
    tracks = {t["name"]: t["keys"] for t in shank["tracks"]}
    assert len(tracks[".quaternion"]) == T + 1 + 2  # every knot, plus the two holds
    assert any(p.startswith("/meshcat/pinsts/robot/visuals/") for p in clips)
    scale = {t["name"]: t["keys"] for t in clips["/meshcat/pinsts/force/shaft"]["tracks"]}[".scale"]
    lengths = np.array([k["value"][1] for k in scale])
    peak = np.hypot(100.0, 400.0)  # N, the fixture's largest force
    assert lengths.max() == pytest.approx(peak * viz.FORCE_SCALE - viz.HEAD_LENGTH, rel=0.02)  # 1 m / 500 N


@pytest.fixture(scope="module")
def browser():
    exe = viz.find_chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is missing in CI (the Makefile's test target installs it)")
        pytest.skip("chromium not installed (apt-get install chromium)")
    return exe


def test_html_renders_both_agents_and_plays(browser, html_file, tmp_path):
    start, later = tmp_path / "start.png", tmp_path / "later.png"
    viz.screenshot(html_file, start, 640, 360, wait_ms=1)  # first pose, sitting
    viz.screenshot(html_file, later, 640, 360, wait_ms=1700)  # end hold, standing
    blue, orange = _colour_masks(start)
    # each agent covers thousands of pixels at this size; a blank or failed WebGL page has none
    assert blue.sum() > 800, f"human's blue: {blue.sum()} pixels"
    assert orange.sum() > 800, f"robot's orange: {orange.sum()} pixels"
    blue_later, _ = _colour_masks(later)
    top_start, top_later = np.nonzero(blue.any(axis=1))[0][0], np.nonzero(blue_later.any(axis=1))[0][0]
    assert top_later < top_start - 20, f"the human did not rise: top row {top_start} -> {top_later}"


def _listening_sockets(pids: set[int]) -> list[tuple[str, int]]:
    """(local address, port) of the LISTEN TCP sockets (IPv4 and IPv6) that the processes hold."""
    inodes = set()
    for pid in pids:
        try:
            for fd in os.listdir(f"/proc/{pid}/fd"):
                link = os.readlink(f"/proc/{pid}/fd/{fd}")
                if link.startswith("socket:["):
                    inodes.add(link[8:-1])
        except OSError:
            pass
    found = []
    for table, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        if not os.path.exists(table):
            continue
        with open(table) as f:
            next(f)
            for line in f:
                fields = line.split()
                local, state, inode = fields[1], fields[3], fields[9]
                if state != "0A" or inode not in inodes:  # 0A: TCP_LISTEN
                    continue
                hex_addr, hex_port = local.split(":")
                raw = bytes.fromhex(hex_addr)
                if v6:
                    words = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                    import ipaddress

                    addr = str(ipaddress.IPv6Address(words))
                else:
                    addr = ".".join(str(b) for b in raw[::-1])
                found.append((addr, int(hex_port, 16)))
    return found


def _descendants(pid: int) -> set[int]:
    pids, children = {pid}, {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            except OSError:
                continue
            children.setdefault(ppid, []).append(int(entry))
    todo = [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            pids.add(child)
            todo.append(child)
    return pids


def _ignores_sigint(pid: int) -> bool:
    with open(f"/proc/{pid}/status") as f:
        mask = next(int(line.split()[1], 16) for line in f if line.startswith("SigIgn:"))
    return bool(mask >> (signal.SIGINT - 1) & 1)


def test_live_viewer_listens_on_loopback_only(solution_file):
    proc = subprocess.Popen(
        [sys.executable, "-X", "faulthandler", "-m", "pinsts.cli", "replay", str(solution_file)]
        + ["--port", "0", "--duration", "60"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = proc.stdout.readline()  # printed once the server listens
        match = re.search(r"http://127\.0\.0\.1:(\d+)/static/", line)
        assert match, f"no URL in {line!r} (stderr: {proc.stderr.read() if proc.poll() is not None else ''})"
        port = int(match.group(1))
        sockets = _listening_sockets(_descendants(proc.pid))
        assert len(sockets) >= 2, sockets  # the web server and meshcat's ZeroMQ socket
        assert ("127.0.0.1", port) in sockets
        assert all(addr == "127.0.0.1" for addr, _ in sockets), sockets
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/static/", timeout=10) as page:
            assert b"MeshCat" in page.read()
        # Ctrl-C is the way out; a shell's background job (pytest run with &) starts with SIGINT
        # ignored, as its children do: then the viewer's other way out, SIGTERM
        proc.send_signal(signal.SIGTERM if _ignores_sigint(proc.pid) else signal.SIGINT)
        try:
            assert proc.wait(timeout=20) == 0
        except subprocess.TimeoutExpired:
            proc.send_signal(signal.SIGABRT)  # faulthandler prints where it hangs
            proc.wait()
            pytest.fail(f"the viewer did not quit on Ctrl-C:\n{proc.stderr.read()[-4000:]}")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


@pytest.mark.parametrize("kind", ["garbage", "foreign", "truncated"])
def test_bad_solution_file_is_one_line_error(kind, solution_file, tmp_path):
    bad = tmp_path / "bad.npz"
    if kind == "garbage":
        bad.write_bytes(b"not a zip file at all\n")
    elif kind == "foreign":
        np.savez(bad, weights=np.ones(3), q=np.zeros((10, 5)))
    else:
        bad.write_bytes(solution_file.read_bytes()[:300])
    out = tmp_path / "replay.html"
    run = _cli("replay", str(bad), "--html", str(out))
    assert run.returncode != 0
    lines = run.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("pinsts replay: error:"), run.stderr
    assert "Traceback" not in run.stderr and not out.exists()
    assert os.listdir(tmp_path) == ["bad.npz"]


def test_missing_folder_and_busy_port(solution_file, tmp_path):
    with pytest.raises(PinstsError, match="does not exist"):
        viz.write_html(solution_file, tmp_path / "nowhere" / "replay.html")
    with viz.LoopbackServer(0) as server, pytest.raises(PinstsError, match="cannot serve meshcat"):
        viz.LoopbackServer(server.port)


# -- the scene as numbers (pinsts.viz.scene: no meshcat)


def test_arrow_runs_from_the_hand_along_the_force_500_n_per_metre():
    from pinsts.viz import scene

    hand = np.array([0.3, 0.0, 1.1])
    placements = scene.arrow_placements(hand, np.array([300.0, 400.0]))  # |F| = 500 N: 1 m long
    M = placements["pinsts/force"]
    np.testing.assert_allclose(M[:3, 3], hand)
    np.testing.assert_allclose(M[:3, 1], [0.6, 0.0, 0.8])  # the arrow's axis, along F
    np.testing.assert_allclose(M[:3, :3].T @ M[:3, :3], np.eye(3), atol=1e-12)
    assert np.linalg.det(M[:3, :3]) == pytest.approx(1.0)
    shaft, head = placements["pinsts/force/shaft"], placements["pinsts/force/head"]
    # a unit shaft stretched to 1 - 0.06 m, centred at half that; the 6 cm head unscaled after it
    np.testing.assert_allclose(np.diag(shaft)[:3], [1.0, 0.94, 1.0])
    np.testing.assert_allclose(shaft[:3, 3], [0.0, 0.47, 0.0])
    np.testing.assert_allclose(np.diag(head)[:3], [1.0, 1.0, 1.0])
    np.testing.assert_allclose(head[:3, 3], [0.0, 0.97, 0.0])
    tip = M @ np.append(head[:3, 3] + [0.0, scene.HEAD_LENGTH / 2, 0.0], 1.0)  # the head's apex
    np.testing.assert_allclose(tip[:3], hand + [0.6, 0.0, 0.8])  # hand + F * FORCE_SCALE
    # 10 N: 2 cm, shorter than the head, which shrinks to a third; no force: pointing up, no length
    M, length = scene.arrow_frame(hand, np.array([0.0, -10.0]))
    assert length == pytest.approx(0.02)
    np.testing.assert_allclose(M[:3, 1], [0.0, 0.0, -1.0])
    pos, scale = scene.arrow_parts(length)["head"]
    np.testing.assert_allclose(scale, [1 / 3] * 3)
    np.testing.assert_allclose(pos, [0.0, 1e-6 + 0.01, 0.0])
    M, length = scene.arrow_frame(hand, np.zeros(2))
    assert length == 0.0
    np.testing.assert_allclose(M[:3, 1], [0.0, 0.0, 1.0])


def test_chair_boxes_from_hip_and_knee():
    from pinsts.viz import scene

    # thigh level at 0.5 m from x = 0 to 0.4 m, a 1.8 m person: segment radius 4.5 cm, boards 3.6 cm
    c = scene.chair(np.array([0.0, 0.0, 0.5]), np.array([0.4, 0.0, 0.5]), 1.8)
    assert c.back == pytest.approx(-0.09)  # two radii behind the hip (deeper than 0.2 height)
    expected = {  # size, centre [m]
        "seat": ((0.39, 0.45, 0.036), (0.105, 0.0, 0.437)),  # top 0.455 = hip - radius, front at 0.3
        "front_leg": ((0.036, 0.45, 0.419), (0.282, 0.0, 0.2095)),
        "back_leg": ((0.036, 0.45, 0.419), (-0.072, 0.0, 0.2095)),
        "backrest": ((0.036, 0.45, 0.45), (-0.072, 0.0, 0.68)),
    }
    assert list(c.parts) == list(expected)
    for name, (size, centre) in expected.items():
        np.testing.assert_allclose(c.parts[name][0], size, err_msg=name)
        np.testing.assert_allclose(c.parts[name][1], centre, err_msg=name)


SCENE_WITHOUT_MESHCAT = """
import sys, json
import numpy as np
for name in ("meshcat", "tornado", "zmq"):
    sys.modules[name] = None  # any import of them fails
from pinsts.viz import scene

s = scene.ReplayScene(sys.argv[1])
first = {k: v.tolist() for k, v in s.placements(0).items()}
s.placements(s.n_frames - 1)
again = {k: v.tolist() for k, v in s.placements(0).items()}
print(json.dumps({"first": first, "again": again, "chair": {k: v for k, v in s.chair.parts.items()},
                  "centre": s.centre.tolist()}))
"""


def test_scene_without_meshcat_chair_under_the_thighs_arrow_at_the_hand(solution_file):
    import pinocchio as pin

    from pinsts.models import human
    from pinsts.solution import load

    run = subprocess.run(
        [sys.executable, "-c", SCENE_WITHOUT_MESHCAT, str(solution_file)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    out = json.loads(run.stdout)
    assert out["first"] == out["again"]  # the reused pinocchio data keeps no state between knots
    first = {k: np.array(v) for k, v in out["first"].items()}
    assert sum(k.startswith("pinsts/human/visuals/") for k in first) >= 5
    assert any(k.startswith("pinsts/robot/visuals/") for k in first)
    # independently: the first frame's hip, knee and hand on a fresh pinocchio data
    s, h = load(solution_file), human(80.0, 1.8)
    d = h.model.createData()
    pin.framesForwardKinematics(h.model, d, s.human_q[0])
    hip, knee = (d.oMi[h.model.getJointId(j)].translation for j in ("hip", "knee"))
    np.testing.assert_allclose(first["pinsts/force"][:3, 3], d.oMf[h.tip].translation, atol=1e-12)
    force = s.robot_force[0]
    np.testing.assert_allclose(first["pinsts/force"][[0, 2], 1], force / np.linalg.norm(force))
    size, centre = out["chair"]["seat"]
    top, front, back = centre[2] + size[2] / 2, centre[0] + size[0] / 2, centre[0] - size[0] / 2
    assert top == pytest.approx(hip[2] - 0.025 * 1.8)  # the thigh's underside
    assert front == pytest.approx(hip[0] + 0.75 * (knee[0] - hip[0]))
    assert back < hip[0] < front < knee[0]  # the seat under the thigh, from behind the hip
    # the scene root's shift: midway from the chair's back to the robot base, at 0.55 height
    x_base = s.robot_base[0, 3]
    np.testing.assert_allclose(out["centre"], [0.5 * (back + x_base), 0.0, 0.55 * 1.8])


# -- a registry robot: Talos drawn with its own URDF meshes (pinsts.viz.scene.ChainPoses)


@pytest.fixture(scope="module")
def talos_file(tmp_path_factory):
    """The must-show Talos situation (75 kg, 1.75 m, R = (10, 300, 30)) planned and written."""
    from pinsts import robots
    from pinsts.plan import plan
    from pinsts.scene import Scene
    from pinsts.situation import Situation

    scene = Scene(base_distance=robots.REGISTRY["talos"].base_distance, assistant="talos")
    p = plan(Situation(75.0, 1.75, (10.0, 300.0, 30.0)), scene=scene)
    return Path(save(tmp_path_factory.mktemp("talos") / "talos.npz", p.to_solution()))


def test_talos_replay_page_has_its_meshes_and_stays_under_20_mb(talos_file, tmp_path):
    out = tmp_path / "talos.html"
    run = _cli("replay", str(talos_file), "--html", str(out))
    assert run.returncode == 0, run.stderr
    assert out.stat().st_size < 20e6, out.stat().st_size
    html = out.read_text(encoding="utf-8")
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", html, re.IGNORECASE)
    commands = _commands(html)
    robot = "/meshcat/pinsts/robot/visuals/"
    meshes = {
        c["path"][len(robot) :]: c["object"]["geometries"][0]
        for c in commands
        if c["type"] == "set_object" and c["path"].startswith(robot)
    }
    # the URDF's visuals, the STL meshes inlined in the page: both legs, the torso, both grippers
    for link in (
        "leg_left_4_link_0",
        "leg_right_4_link_0",
        "torso_2_link_0",
        "gripper_left_fingertip_1_link_0",
    ):
        assert meshes[link]["format"] == "stl" and len(meshes[link]["data"].data) > 1000, link
    assert len(meshes) >= 40
    (anim,) = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"]: {t["name"]: t["keys"] for t in a["clip"]["tracks"]} for a in anim["animations"]}
    # the right side's mirrored meshes (URDF scale 1 -1 1) keep their mirror in the animation
    right = clips[robot + "leg_right_4_link_0"]
    scale = np.array([k["value"] for k in right[".scale"]])
    np.testing.assert_allclose(scale, np.tile([1.0, -1.0, 1.0], (len(scale), 1)))
    assert len(scale) == len(right[".position"]) == len(right[".quaternion"])
    assert ".scale" not in clips[robot + "leg_left_4_link_0"]
    knee = np.array([k["value"] for k in right[".position"]])
    assert np.ptp(knee, axis=0).max() > 0.01  # the knee moves


def test_talos_gripper_in_the_scene_follows_the_hand_and_its_soles_stay_on_the_ground(talos_file):
    """The placements the viewer gets, read back into the URDF's links: the left gripper (the mean of
    its fingertips, the planar chain's end-effector) at the human's hand within 1 cm in the sagittal
    plane at five knots, and both soles on the ground."""
    import pinocchio as pin

    from pinsts.models import human
    from pinsts.solution import load
    from pinsts.viz import scene

    replay = scene.ReplayScene(talos_file)
    s, robot = load(talos_file), replay.agents["robot"]
    assert isinstance(robot, scene.ChainPoses)
    model, geoms = robot.model, {g.name: g for g in robot.geometry.geometryObjects}
    h = human(s.mass, s.height)
    hd = h.model.createData()

    def link_in_world(placements, link, visual=None):
        """World (4, 4) placement of a URDF link from the scene placement of a visual on the same
        joint (its own by default)."""
        visual = f"{link}_0" if visual is None else visual
        g = geoms[visual]
        node = placements[f"pinsts/robot/visuals/{visual}"] @ np.diag([*(1.0 / g.meshScale), 1.0])
        frame = model.frames[model.getFrameId(link)]
        assert frame.parentJoint == g.parentJoint
        return s.robot_base @ node @ np.linalg.inv(g.placement.homogeneous) @ frame.placement.homogeneous

    for i in np.linspace(0, s.T, 5).astype(int):
        placements = replay.placements(i)
        gripper = np.mean([link_in_world(placements, link)[:3, 3] for link in robot.hand_links], axis=0)
        pin.framesForwardKinematics(h.model, hd, s.executed_human_q[i])
        hand = hd.oMf[h.tip].translation
        assert np.linalg.norm((gripper - hand)[[0, 2]]) < 0.01, (i, gripper, hand)
        assert 0.2 < -gripper[1] < 0.4  # the left gripper, beside the sagittal plane (towards -y)
        for side in ("left", "right"):  # the soles have no visual: the ankle's, on the same joint
            sole = link_in_world(placements, f"{side}_sole_link", f"leg_{side}_6_link_0")
            assert abs(sole[2, 3]) < 1e-3 and abs(sole[2, 2] - 1.0) < 1e-6, (i, side, sole)
    # the robot moved: the first and last knots' gripper differ by more than 5 cm
    first, last = (robot.tip(s.robot_q[k]) for k in (0, s.T))
    assert np.linalg.norm(first - last) > 0.05


def test_human_meshes_page_holds_the_scaled_stl_segments_on_their_joints(solution_file, tmp_path):
    """``--human-meshes``: the page is written, self-contained and under 20 MB, with human_description's
    STL meshes; at several knots each segment's main mesh, read back through its scaled placement, puts
    the description's two joints of that segment on the planar human's joints within 1 cm (so its length
    is the Table I length)."""
    from pinsts.models import human
    from pinsts.viz.scene import HumanMeshPoses, ReplayScene

    out = tmp_path / "human.html"
    run = _cli("replay", str(solution_file), "--html", str(out), "--human-meshes")
    assert run.returncode == 0, run.stderr
    assert out.stat().st_size < 20e6, out.stat().st_size
    html = out.read_text(encoding="utf-8")
    assert not re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", html, re.IGNORECASE)
    prefix = "/meshcat/pinsts/human/visuals/"
    meshes = {
        c["path"][len(prefix) :]: c["object"]["geometries"][0]
        for c in _commands(html)
        if c["type"] == "set_object" and c["path"].startswith(prefix)
    }
    for node in ("left_lowerleg_0", "left_upperleg_0", "middle_thorax_0", "left_lowerarm_0", "left_foot_0"):
        assert meshes[node]["format"] == "stl" and len(meshes[node]["data"].data) > 1000, node
    assert not any(node.startswith(("shank", "thigh")) for node in meshes)  # no capsules

    scene = ReplayScene(solution_file, human_meshes=True)
    poses = scene.agents["human"]
    assert isinstance(poses, HumanMeshPoses)
    anthro = human(80.0, 1.8).anthro
    main = {  # segment -> (its main mesh, its lower and upper joint in the planar chain)
        "shank": ("left_lowerleg_0", "ankle", "knee"),
        "thigh": ("left_upperleg_0", "knee", "hip"),
        "trunk": ("middle_thorax_0", "hip", "shoulder"),
        "upper_arm": ("left_upperarm_1", "shoulder", "elbow"),
        "forearm": ("left_lowerarm_0", "elbow", None),
    }
    for i in (0, scene.n_frames // 2, scene.n_frames - 1):
        q = scene.human_q[i]
        placements = scene.placements(i)
        names = ("ankle", "knee", "hip", "shoulder", "elbow")
        joints = dict(zip(names, poses.joints(q, names)))
        joints[None] = poses.tip(q)
        for segment, (mesh, lower, upper) in main.items():
            node = f"pinsts/human/visuals/{mesh}"
            T = placements[node]
            a, b = [(T @ np.r_[p, 1.0])[:3] for p in poses.ends[node]]
            assert np.linalg.norm(a - joints[lower]) < 0.01, (i, segment, lower)
            assert np.linalg.norm(b - joints[upper]) < 0.01, (i, segment, upper)
            length = anthro.segment(segment).length
            assert abs(np.linalg.norm(b - a) - length) < 0.1 * length, (i, segment)
        # the lower-leg mesh's own origin is at the knee (the description's lower leg hangs from it)
        shank = placements["pinsts/human/visuals/left_lowerleg_0"]
        assert np.linalg.norm(shank[:3, 3] - joints["knee"]) < 0.01
        assert np.linalg.norm(placements["pinsts/human/visuals/left_foot_0"][:3, 3] - joints["ankle"]) < 0.01


def test_human_meshes_without_the_package_is_one_line(solution_file, tmp_path, monkeypatch):
    import importlib.metadata

    from pinsts.viz.scene import ReplayScene

    real = importlib.metadata.distribution

    def missing(name):
        if name == "example-robot-data":
            raise importlib.metadata.PackageNotFoundError(name)
        return real(name)

    monkeypatch.setattr(importlib.metadata, "distribution", missing)
    with pytest.raises(PinstsError) as err:
        ReplayScene(solution_file, human_meshes=True)
    assert "\n" not in str(err.value) and "example-robot-data" in str(err.value)
