"""Replay a solution in meshcat: both agents, their CoMs, the ground, a chair and the interaction force.

The only module that imports meshcat. One scene serves three uses:

- ``Replay(solution)``: a live meshcat viewer; ``play()`` streams the motion in real time from Python,
  ``animate()`` hands the browser a looping animation (meshcat's animation panel can pause and scrub it);
- ``write_html(solution, path)``: the same animated scene as one self-contained HTML page (three.js and
  the scene are inlined; it works offline), written atomically;
- ``pinsts replay FILE.npz [--html FILE.html]``: both, from the command line (``add_replay_parser``).

Scene (world frame, z up; meshcat converts to three.js' y-up itself):

- human blue, robot orange (paper Fig. 1), a dark sphere at each segment's CoM (from the URDF visuals,
  built with ``pin.buildGeomFromUrdfString``; two pinocchio ``MeshcatVisualizer`` objects share one
  viewer under the root nodes ``pinsts/human`` and ``pinsts/robot``; the robot's root node carries
  ``robot_base``);
- a light ground slab, and a grey chair whose seat lies under the human's thighs in the first frame
  (seat top at the hip joint minus the segment radius, front edge ``CHAIR_FRONT`` of the way from the hip
  to the knee), with a backrest behind the trunk;
- the interaction force on the human's hand, world frame, as a red arrow starting at the hand, pointing
  along the force, ``FORCE_SCALE`` m per N long (1 m per 500 N). It is the robot problem's ``F'``
  (``robot_force``) when the file has it, else the planned ``F*`` (``force``); knot t shows step t's
  force, the last knot repeats the last step's.

The scene root ``pinsts`` is shifted so that the point between the agents at mid-height sits at meshcat's
origin: meshcat 0.3.2's camera orbits the origin and cannot be retargeted (nor do pinocchio's camera
presets work with it). The camera looks from -y (the human on the left, the robot on the right).

Timing: knot i is shown at ``time[i] - time[0]`` seconds; the animation holds the first pose
``HOLD_START`` s and the last one ``HOLD_END`` s, then loops.

The meshcat server (``LoopbackServer``) runs in a thread of this process and binds both of its sockets,
the browser's HTTP/websocket one and the ZeroMQ one, to 127.0.0.1 only: meshcat's own ``Visualizer()``
would start a server whose websocket listens on every interface.
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import functools
import io
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time as _time
import warnings
from typing import TYPE_CHECKING, Self

import numpy as np

from .atomic import write_text
from .checks import check_writable
from .errors import PinstsError
from .solution import Solution, load

if TYPE_CHECKING:
    import meshcat

# meshcat, tornado, zmq and pinocchio are imported where used: the CLI registers ``replay`` from this
# module, and ``pinsts --help`` should not pay their 1-2 s of import time.

LOOPBACK = "127.0.0.1"
DEFAULT_PORT = 7000  # meshcat's usual web port; the live viewer falls back to a free port if taken
FORCE_SCALE = 1.0 / 500.0  # m per N
FORCE_COLOR = 0xD62728  # red
GROUND_COLOR = 0xD9D9D9
BACKGROUND_TOP = 0xFFFFFF  # meshcat's default background is blue: it would pass for the human's colour
BACKGROUND_BOTTOM = 0xE6E6E6
CHAIR_COLOR = 0x8C8C8C
CHAIR_FRONT = 0.75  # seat front edge, fraction of the way from the hip to the knee (first frame)
HEAD_LENGTH = 0.06  # m, arrow head
HOLD_START = 0.5  # s
HOLD_END = 1.0  # s
ROOT = "pinsts"
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--hide-scrollbars",
)


# ----------------------------------------------------------------------------------------------------
# meshcat server on loopback


@functools.cache
def _bridge_class():
    import tornado.httpserver
    import tornado.ioloop
    import tornado.netutil
    import zmq

    with warnings.catch_warnings():  # meshcat 0.3.2 imports pyzmq's deprecated zmq.eventloop.ioloop
        warnings.simplefilter("ignore", DeprecationWarning)
        from meshcat.servers.tree import SceneTree
        from meshcat.servers.zmqserver import ZMQWebSocketBridge

    class LoopbackBridge(ZMQWebSocketBridge):
        """meshcat 0.3.2's ZMQ/websocket bridge with both sockets bound to 127.0.0.1.

        The stock ``__init__`` calls ``Application.listen(port)``, which binds every interface; this
        one sets up the same state (app, ZMQ stream, scene tree) and binds the HTTP server to loopback
        itself. ``port=0`` takes a free port; the ZMQ socket always takes a free one.
        """

        def __init__(self, port: int = 0):  # deliberately not calling super().__init__
            self.host = LOOPBACK
            self.websocket_pool = set()
            self.app = self.make_app()
            self.ioloop = tornado.ioloop.IOLoop.current()
            self.zmq_socket, self.zmq_stream, _ = self.setup_zmq(f"tcp://{LOOPBACK}:*")
            self.zmq_url = self.zmq_socket.getsockopt_string(zmq.LAST_ENDPOINT)
            sockets = tornado.netutil.bind_sockets(port, address=LOOPBACK)
            self.http_server = tornado.httpserver.HTTPServer(self.app)
            self.http_server.add_sockets(sockets)
            self.fileserver_port = sockets[0].getsockname()[1]
            self.web_url = f"http://{LOOPBACK}:{self.fileserver_port}/static/"
            self.tree = SceneTree()

        def shutdown(self) -> None:
            self.http_server.stop()
            for ws in list(self.websocket_pool):
                ws.close()
            self.zmq_stream.close(linger=0)
            self.ioloop.stop()

    return LoopbackBridge


class LoopbackServer:
    """A meshcat server in a daemon thread of this process, listening on 127.0.0.1 only.

    Parameters
    ----------
    port : web port (HTTP and websocket); 0 takes a free one. Raises ``PinstsError`` if it is taken.

    Attributes
    ----------
    zmq_url : str, e.g. ``tcp://127.0.0.1:43211`` (for ``meshcat.Visualizer(zmq_url=...)``)
    web_url : str, e.g. ``http://127.0.0.1:7000/static/`` (open it in a browser)
    port : int, the web port
    """

    def __init__(self, port: int = 0):
        self._ready = threading.Event()
        self._error: BaseException | None = None
        self._bridge = None
        self._thread = threading.Thread(target=self._run, args=(port,), name="meshcat-server", daemon=True)
        self._thread.start()
        self._ready.wait(30.0)
        if self._error is not None:
            if isinstance(self._error, OSError):
                raise PinstsError(f"cannot serve meshcat on {LOOPBACK}:{port}: {self._error.strerror}")
            raise self._error
        if self._bridge is None:
            raise PinstsError("the meshcat server did not start within 30 s")
        self.zmq_url = self._bridge.zmq_url
        self.web_url = self._bridge.web_url
        self.port = self._bridge.fileserver_port

    def _run(self, port: int) -> None:
        loop = asyncio.new_event_loop()
        asyncio.set_event_loop(loop)
        try:
            self._bridge = _bridge_class()(port)
        except Exception as e:  # noqa: BLE001  (re-raised by __init__ in the calling thread)
            self._error = e
            self._ready.set()
            loop.close()
            return
        self._ready.set()
        try:
            self._bridge.run()
        finally:
            self._bridge.zmq_socket.close(linger=0)
            loop.close()

    def close(self) -> None:
        """Stop the server and wait for its thread."""
        if self._bridge is not None and self._thread.is_alive():
            self._bridge.ioloop.add_callback(self._bridge.shutdown)
            self._thread.join(10.0)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _free_or_default_port(port: int | None) -> int:
    """``port`` if given; else meshcat's usual 7000 when it is free on loopback, else 0 (any)."""
    if port is not None:
        return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((LOOPBACK, DEFAULT_PORT))
        except OSError:
            return 0
    return DEFAULT_PORT


# ----------------------------------------------------------------------------------------------------
# the scene


def _rgb(color: int) -> tuple[float, float, float]:
    return ((color >> 16 & 255) / 255, (color >> 8 & 255) / 255, (color & 255) / 255)


def _arrow_frame(hand: np.ndarray, force: np.ndarray) -> tuple[np.ndarray, float]:
    """Placement (4, 4) of the arrow group (local +y along the force, origin at the hand) and its
    length [m]. ``hand`` (3,) world position [m]; ``force`` (2,) world (Fx, Fz) [N]."""
    f = np.array([force[0], 0.0, force[1]])
    norm = float(np.linalg.norm(f))
    d = f / norm if norm > 1e-9 else np.array([0.0, 0.0, 1.0])
    M = np.eye(4)
    M[:3, 1] = d
    M[:3, 2] = (0.0, 1.0, 0.0)
    M[:3, 0] = np.cross(d, M[:3, 2])
    M[:3, 3] = hand
    return M, norm * FORCE_SCALE


def _arrow_parts(length: float) -> dict[str, tuple[list, list]]:
    """Position and scale of the shaft (unit cylinder) and head (unit-height cone) in the arrow frame."""
    head = min(HEAD_LENGTH, length)
    shaft = max(length - head, 1e-6)
    s = max(head / HEAD_LENGTH, 1e-6)
    return {
        "shaft": ([0.0, shaft / 2, 0.0], [1.0, shaft, 1.0]),
        "head": ([0.0, shaft + head / 2, 0.0], [s, s, s]),
    }


class Replay:
    """Both agents of a solution in one meshcat scene.

    Parameters
    ----------
    solution : a ``Solution`` or the path of a solution file
    port : web port of the live server; None: 7000 if free, else any free port; 0: any free port
    server : an existing ``LoopbackServer`` to use instead of starting one

    Attributes
    ----------
    solution : Solution
    server : LoopbackServer
    vis : meshcat.Visualizer
    url : str, where a browser shows the scene
    n_frames : int, T + 1 knots
    dt : float [s], the knots' spacing (meta ``dt``, else from ``time``)
    """

    def __init__(self, solution: Solution | str | os.PathLike, port: int | None = None, server=None):
        import meshcat

        from .models import ROBOT_HEIGHT, ROBOT_MASS, human, make_agent

        self.solution = solution if isinstance(solution, Solution) else load(solution)
        s = self.solution
        self._own_server = server is None
        self.server = LoopbackServer(_free_or_default_port(port)) if server is None else server
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL on stdout
                self.vis = meshcat.Visualizer(zmq_url=self.server.zmq_url)
            self.url = self.server.web_url
            self.time = np.asarray(s.time, dtype=float) - float(s.time[0])
            self.n_frames = len(self.time)
            dt = s.meta.get("dt") if isinstance(s.meta, dict) else None
            self.dt = (
                float(dt) if isinstance(dt, (int, float)) and dt > 0 else float(np.mean(np.diff(self.time)))
            )
            self.human = human(s.mass, s.height)
            self.robot = make_agent("robot", ROBOT_MASS, ROBOT_HEIGHT) if s.has_robot else None
            self.force = s.robot_force if s.robot_force is not None else s.force
            self._viz = {"human": self._load_agent(self.human, "human")}
            if self.robot is not None:
                self._viz["robot"] = self._load_agent(self.robot, "robot")
                self.vis[f"{ROOT}/robot"].set_transform(np.asarray(s.robot_base, dtype=float))
            self._build_static()
            self.show(0)
        except BaseException:
            self.close()
            raise

    # -- building

    def _load_agent(self, agent, name: str):
        import pinocchio as pin
        from pinocchio.visualize import MeshcatVisualizer

        geom = pin.buildGeomFromUrdfString(agent.model, agent.urdf, pin.GeometryType.VISUAL)
        viz = MeshcatVisualizer(agent.model, None, geom)
        viz.initViewer(viewer=self.vis)
        viz.loadViewerModel(rootNodeName=f"{ROOT}/{name}")
        return viz

    @property
    def _human_q(self) -> np.ndarray:
        """The human shown: as the robot moved it (``executed_human_q``) when the file has a robot."""
        s = self.solution
        return s.executed_human_q if s.has_robot else s.human_q

    def _hand(self, i: int) -> np.ndarray:
        import pinocchio as pin

        m, d = self.human.model, self.human.model.createData()
        pin.framesForwardKinematics(m, d, self._human_q[i])
        return d.oMf[self.human.tip].translation.copy()

    def _build_static(self) -> None:
        import meshcat.geometry as mg
        import pinocchio as pin

        vis, h = self.vis, self.solution.height
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Background"].set_property("top_color", list(_rgb(BACKGROUND_TOP)))
        vis["/Background"].set_property("bottom_color", list(_rgb(BACKGROUND_BOTTOM)))
        vis[f"{ROOT}/ground"].set_object(mg.Box([4.0, 1.5, 0.01]), mg.MeshLambertMaterial(color=GROUND_COLOR))
        vis[f"{ROOT}/ground"].set_transform(_translation(0.2, 0.0, -0.005))
        # chair from the first frame's hip and knee
        m, d = self.human.model, self.human.model.createData()
        pin.framesForwardKinematics(m, d, self.solution.human_q[0])
        knee = d.oMi[m.getJointId("knee")].translation
        hip = d.oMi[m.getJointId("hip")].translation
        radius = 0.025 * h  # the URDF's segment radius
        top = max(hip[2] - radius, 0.1 * h)
        front = hip[0] + CHAIR_FRONT * (knee[0] - hip[0])
        back = min(hip[0] - 2 * radius, front - 0.2 * h)
        thick, width, material = 0.02 * h, 0.25 * h, mg.MeshLambertMaterial(color=CHAIR_COLOR)
        parts = {
            "seat": ((front - back, width, thick), (0.5 * (front + back), 0.0, top - thick / 2)),
            "front_leg": ((thick, width, top - thick), (front - thick / 2, 0.0, (top - thick) / 2)),
            "back_leg": ((thick, width, top - thick), (back + thick / 2, 0.0, (top - thick) / 2)),
            "backrest": ((thick, width, 0.25 * h), (back + thick / 2, 0.0, top + 0.125 * h)),
        }
        for name, (size, centre) in parts.items():
            vis[f"{ROOT}/chair/{name}"].set_object(mg.Box(list(size)), material)
            vis[f"{ROOT}/chair/{name}"].set_transform(_translation(*centre))
        # force arrow along the group's +y: a unit-length shaft stretched to the length, and a cone
        # HEAD_LENGTH long, shrunk uniformly only when the whole arrow is shorter than that
        red = mg.MeshLambertMaterial(color=FORCE_COLOR)
        vis[f"{ROOT}/force/shaft"].set_object(mg.Cylinder(1.0, 0.012 * h), red)
        vis[f"{ROOT}/force/head"].set_object(
            mg.Cylinder(HEAD_LENGTH, radiusTop=0.0, radiusBottom=0.025 * h), red
        )
        # camera: side view from -y. meshcat 0.3.2 orbits the world origin and has no command to move
        # that target, so the scene root is shifted instead: the point between the agents at
        # mid-height comes to the origin.
        x_max = float(np.asarray(self.solution.robot_base)[0, 3]) if self.solution.has_robot else 0.4 * h
        self.centre = np.array([0.5 * (back + x_max), 0.0, 0.55 * h])
        vis[ROOT].set_transform(_translation(*-self.centre))
        # three.js camera coordinates under the rotated node: (x, z, -y) of the world
        vis["/Cameras/default/rotated/<object>"].set_property("position", [0.0, 0.1 * h, 1.05 * h])

    # -- frames

    def placements(self, i: int) -> dict[str, np.ndarray]:
        """Scene paths (relative to the viewer root) -> 4x4 transforms of knot ``i``.

        Arrow parts get their scale in the matrix."""
        import pinocchio as pin

        s, out = self.solution, {}
        qs = {"human": self._human_q[i], "robot": None if s.robot_q is None else s.robot_q[i]}
        for name, viz in self._viz.items():
            pin.forwardKinematics(viz.model, viz.data, qs[name])
            pin.updateGeometryPlacements(viz.model, viz.data, viz.visual_model, viz.visual_data)
            for k, g in enumerate(viz.visual_model.geometryObjects):
                out[viz.getViewerNodeName(g, pin.GeometryType.VISUAL)] = viz.visual_data.oMg[k].homogeneous
        M, length = _arrow_frame(self._hand(i), self.force[min(i, s.T - 1)])
        out[f"{ROOT}/force"] = M
        for part, (pos, scale) in _arrow_parts(length).items():
            T = np.diag([*scale, 1.0])
            T[:3, 3] = pos
            out[f"{ROOT}/force/{part}"] = T
        return out

    def show(self, i: int) -> None:
        """Put the scene at knot ``i``."""
        for path, T in self.placements(i).items():
            self.vis[path].set_transform(T)

    def play(self, speed: float = 1.0) -> None:
        """Stream the motion to the viewer in real time (``speed`` x), dropping frames if late."""
        start = _time.perf_counter()
        i = 0
        while i < self.n_frames:
            now = (_time.perf_counter() - start) * speed
            i = max(i, int(np.searchsorted(self.time, now, side="right")) - 1)
            self.show(i)
            if i == self.n_frames - 1:
                break
            i += 1
            wait = self.time[i] / speed - (_time.perf_counter() - start)
            if wait > 0:
                _time.sleep(wait)

    def animation(self) -> meshcat.animation.Animation:
        """The motion as a meshcat animation at ``1/dt`` frames per second, holding both ends."""
        import meshcat.animation

        fps = 1.0 / self.dt
        anim = meshcat.animation.Animation(default_framerate=fps)
        hold0 = HOLD_START * fps
        keys = [(k, hold0 + t * fps) for k, t in enumerate(self.time)]
        keys = [(0, 0.0), *keys, (self.n_frames - 1, keys[-1][1] + HOLD_END * fps)]
        for k, frame in keys:
            with anim.at_frame(self.vis, frame) as f:
                for path, T in self.placements(k).items():
                    if path.startswith(f"{ROOT}/force/"):  # scaled parts: position and scale tracks
                        f[path].set_property("position", "vector3", [float(x) for x in T[:3, 3]])
                        f[path].set_property("scale", "vector3", [float(T[j, j]) for j in range(3)])
                    else:
                        f[path].set_transform(T)
        return anim

    def animate(self, loop: bool = True) -> None:
        """Give the viewer the motion as an animation; it plays in the browser (looping if ``loop``)."""
        self.vis.set_animation(self.animation(), play=True, repetitions=math.inf if loop else 1)

    def html(self, loop: bool = True) -> str:
        """The animated scene as one self-contained HTML page (three.js inlined, no external URLs)."""
        self.animate(loop)
        return self.vis.static_html()

    def close(self) -> None:
        """Disconnect and, if this replay started it, stop the server."""
        vis = getattr(self, "vis", None)
        if vis is not None:
            vis.window.zmq_socket.close(linger=0)
        if self._own_server and getattr(self, "server", None) is not None:
            self.server.close()

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _translation(x: float, y: float, z: float) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = (x, y, z)
    return T


# ----------------------------------------------------------------------------------------------------
# files


def write_html(solution: Solution | str | os.PathLike, path: str | os.PathLike, loop: bool = True) -> str:
    """Write the animated scene of ``solution`` to ``path`` as a self-contained HTML page, atomically
    (temporary file in the same folder, then rename). Returns the path."""
    path = check_writable(path)
    with Replay(solution, port=0) as replay:
        text = replay.html(loop)
    write_text(path, text)
    return path


def find_chromium() -> str | None:
    """Path of a Chromium/Chrome executable, or None."""
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        exe = shutil.which(name)
        if exe:
            return exe
    return None


def screenshot(
    html: str | os.PathLike,
    png: str | os.PathLike,
    width: int = 1280,
    height: int = 720,
    wait_ms: int = 1000,
    timeout: float = 120.0,
) -> str:
    """Render ``html`` in headless Chromium (WebGL in software, SwiftShader) and save a PNG screenshot.

    The page runs for ``wait_ms`` ms of virtual time first (the scene loads, then the animation plays:
    it holds the first pose ``HOLD_START`` s, so 1 ms to ~400 ms shows the start). Raises ``PinstsError`` if Chromium is missing or fails.
    """
    exe = find_chromium()
    if exe is None:
        raise PinstsError("no chromium found (Debian: apt-get install chromium)")
    html, png = os.path.abspath(html), os.path.abspath(png)
    profile = tempfile.mkdtemp(prefix="pinsts-chromium-")
    # --virtual-time-budget hangs with --disable-gpu (docs/design.md, Pitfalls): leave that flag out here
    flags = [f for f in CHROMIUM_FLAGS if f != "--disable-gpu"]
    cmd = [
        exe,
        *flags,
        f"--user-data-dir={profile}",
        f"--window-size={width},{height}",
        f"--virtual-time-budget={max(1, int(wait_ms))}",
        f"--screenshot={png}",
        "file://" + html,
    ]
    # its own process group, so that a timeout ends the browser's helper processes too
    proc = subprocess.Popen(
        cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True
    )
    try:
        _, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise PinstsError(f"chromium did not finish the screenshot within {timeout:g} s") from None
    finally:
        shutil.rmtree(profile, ignore_errors=True)
    if proc.returncode != 0 or not os.path.isfile(png):
        last = (stderr.strip().splitlines() or ["no output"])[-1]
        raise PinstsError(f"chromium failed (exit {proc.returncode}): {last}")
    return png


# ----------------------------------------------------------------------------------------------------
# command line


def serve(
    solution: Solution | str | os.PathLike,
    port: int | None = None,
    duration: float | None = None,
    loop: bool = True,
    announce=print,
) -> dict:
    """Open the live viewer on 127.0.0.1, announce its URL, and keep serving the looping animation
    until Ctrl-C (SIGINT), SIGTERM or ``duration`` seconds. Returns a summary."""

    def stop(signum, frame):
        raise KeyboardInterrupt

    main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, stop) if main_thread else None
    try:
        with Replay(solution, port=port) as replay:
            replay.animate(loop)
            announce(f"meshcat viewer: {replay.url}  (Ctrl-C to quit)")
            start = _time.perf_counter()
            try:
                while duration is None or _time.perf_counter() - start < duration:
                    _time.sleep(0.1)
            except KeyboardInterrupt:
                pass
            return {"url": replay.url, "frames": replay.n_frames, "duration_s": float(replay.time[-1])}
    finally:
        if main_thread:
            signal.signal(signal.SIGTERM, previous)


def cmd_replay(args) -> dict:
    """``pinsts replay``: the live viewer, or ``--html`` to write the page and exit."""
    if args.html is not None:
        check_writable(args.html)  # before any work
    solution = load(args.file)
    summary = {
        "file": args.file,
        "frames": len(solution.time),
        "duration_s": float(solution.time[-1] - solution.time[0]),
    }
    if args.html is not None:
        write_html(solution, args.html, loop=not args.no_loop)
        summary["html"] = args.html
        if not args.json:
            print(f"wrote {args.html} ({summary['frames']} frames, {summary['duration_s']:g} s)")
        return summary

    def announce(text: str) -> None:
        print(text, file=sys.stderr if args.json else sys.stdout, flush=True)

    summary.update(serve(solution, args.port, args.duration, loop=not args.no_loop, announce=announce))
    return summary


def _port(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535, got {text}")
    return value


def _duration(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"must be a non-negative number of seconds, got {text!r}")
    return value


def add_replay_parser(sub) -> argparse.ArgumentParser:
    """Register ``pinsts replay`` on the CLI's subparsers."""
    p = sub.add_parser(
        "replay",
        help="show a solution in meshcat (live on 127.0.0.1, or as a self-contained HTML page)",
        description="Replay both agents of a solution file: human blue, robot orange, CoM spheres, the "
        "ground, a chair and the hand force as an arrow (1 m per 500 N). Without --html, serves a live "
        "meshcat viewer on 127.0.0.1 only, prints its URL and loops the motion in real time until Ctrl-C.",
    )
    p.add_argument("file", help="solution file (.npz) from pinsts solve")
    p.add_argument("--html", metavar="FILE.html", help="write an offline animated HTML page and exit")
    p.add_argument(
        "--port",
        type=_port,
        default=None,
        help="web port of the live viewer (default 7000, else any free one)",
    )
    p.add_argument("--duration", type=_duration, default=None, help="quit the live viewer after SECONDS")
    p.add_argument("--no-loop", action="store_true", help="play the motion once instead of looping")
    p.add_argument("--json", action="store_true", help="print a JSON summary on stdout")
    p.set_defaults(func=cmd_replay)
    return p


def main(argv: list[str] | None = None) -> int:
    """``python -m pinsts.viz screenshot SOLUTION.npz OUT.png``: render the replay page to a PNG."""
    parser = argparse.ArgumentParser(prog="python -m pinsts.viz")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("screenshot", help="screenshot the replay page of a solution (headless chromium)")
    p.add_argument("file", help="solution file (.npz)")
    p.add_argument("png", help="PNG to write")
    p.add_argument("--width", type=int, default=1280)
    p.add_argument("--height", type=int, default=720)
    args = parser.parse_args(argv)
    try:
        with tempfile.TemporaryDirectory(prefix="pinsts-replay-") as tmp:
            html = write_html(args.file, os.path.join(tmp, "replay.html"))
            screenshot(html, args.png, args.width, args.height)
    except PinstsError as e:
        print(f"pinsts.viz {args.command}: error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
