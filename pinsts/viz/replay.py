"""``Replay``: a solution's scene (``scene.ReplayScene``) in a live meshcat viewer on a ``LoopbackServer``.

``play()`` streams the motion in real time from Python; ``animate()`` hands the browser a looping
animation (meshcat's animation panel can pause and scrub it); ``html()`` is that animated scene as one
self-contained page. Human blue, robot orange (the URDFs' colours, paper Fig. 1), a dark sphere at each
segment's CoM, from the URDF visuals: two pinocchio ``MeshcatVisualizer`` objects share one viewer under
the root nodes ``pinsts/human`` and ``pinsts/robot``; the robot's root node carries ``robot_base``. A
registry robot (Talos) is its URDF's full model with its own meshes (``scene.ChainPoses``); its mirrored
meshes (the right side's ``scale="1 -1 1"``) get a scale track besides position and rotation.

Timing: knot i is shown at ``time[i] - time[0]`` seconds; the animation holds the first pose
``HOLD_START`` s and the last one ``HOLD_END`` s, then loops.

meshcat (and pinocchio's meshcat visualizer) are imported when a replay starts, not with this module.
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import time as _time
from typing import TYPE_CHECKING, Self

import numpy as np

from ..solution import Solution
from . import scene
from .scene import ARROWS, FORCE, PUSH, ROOT, ReplayScene
from .server import LoopbackServer, free_or_default_port

if TYPE_CHECKING:
    import meshcat


class Replay:
    """Both agents of a solution in one meshcat scene.

    Parameters
    ----------
    solution : a ``Solution`` or the path of a solution file
    port : web port of the live server; None: 7000 if free, else any free port; 0: any free port
    server : an existing ``LoopbackServer`` to use instead of starting one
    human_meshes : the human with ``human_description``'s segment meshes (``scene.HumanMeshPoses``)

    Attributes
    ----------
    solution : Solution
    scene : ReplayScene, what is shown (placements knot by knot)
    server : LoopbackServer
    vis : meshcat.Visualizer
    url : str, where a browser shows the scene
    time : (T+1,) [s] from 0; n_frames : int, T + 1 knots
    dt : float [s], the knots' spacing (meta ``dt``, else from ``time``)
    """

    def __init__(
        self,
        solution: Solution | str | os.PathLike,
        port: int | None = None,
        server=None,
        human_meshes: bool = False,
    ):
        import meshcat

        self.scene = ReplayScene(solution, human_meshes)
        self.solution, self.time = self.scene.solution, self.scene.time
        self.n_frames, self.dt = self.scene.n_frames, self.scene.dt
        self._own_server = server is None
        self.server = LoopbackServer(free_or_default_port(port)) if server is None else server
        try:
            with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL on stdout
                self.vis = meshcat.Visualizer(zmq_url=self.server.zmq_url)
            self.url = self.server.web_url
            for poses in self.scene.agents.values():
                self._load_agent(poses)
            if self.scene.robot_base is not None:
                self.vis[f"{ROOT}/robot"].set_transform(self.scene.robot_base)
            self._build_static()
            self.show(0)
        except BaseException:
            self.close()
            raise

    # -- building

    def _load_agent(self, poses: scene.AgentPoses | scene.ChainPoses) -> None:
        """The agent's visuals under its root node (pinocchio's visualizer, on the scene's data)."""
        from pinocchio.visualize import MeshcatVisualizer

        model = poses.model
        viz = MeshcatVisualizer(model, None, poses.geometry, data=poses.data, visual_data=poses.geometry_data)
        viz.initViewer(viewer=self.vis)
        viz.loadViewerModel(rootNodeName=poses.root)

    def _build_static(self) -> None:
        """Background, ground, chair, the arrow's shapes, the scene root's shift and the camera."""
        import meshcat.geometry as mg

        vis, h = self.vis, self.solution.height
        vis["/Grid"].set_property("visible", False)
        vis["/Axes"].set_property("visible", False)
        vis["/Background"].set_property("top_color", list(scene.rgb(scene.BACKGROUND_TOP)))
        vis["/Background"].set_property("bottom_color", list(scene.rgb(scene.BACKGROUND_BOTTOM)))
        ground = mg.MeshLambertMaterial(color=scene.GROUND_COLOR)
        vis[f"{ROOT}/ground"].set_object(mg.Box(list(scene.GROUND_SIZE)), ground)
        vis[f"{ROOT}/ground"].set_transform(scene.translation(*scene.GROUND_CENTRE))
        material = mg.MeshLambertMaterial(color=scene.CHAIR_COLOR)
        for name, (size, centre) in self.scene.chair.parts.items():
            vis[f"{ROOT}/chair/{name}"].set_object(mg.Box(list(size)), material)
            vis[f"{ROOT}/chair/{name}"].set_transform(scene.translation(*centre))
        # the arrow along the group's +y: a unit-length shaft and a HEAD_LENGTH cone (scene.arrow_parts)
        red = mg.MeshLambertMaterial(color=scene.FORCE_COLOR)
        vis[f"{FORCE}/shaft"].set_object(mg.Cylinder(1.0, scene.SHAFT_RADIUS * h), red)
        head = mg.Cylinder(scene.HEAD_LENGTH, radiusTop=0.0, radiusBottom=scene.HEAD_RADIUS * h)
        vis[f"{FORCE}/head"].set_object(head, red)
        if self.scene.push is not None:  # a simulation's push on the trunk, green
            green = mg.MeshLambertMaterial(color=scene.PUSH_COLOR)
            vis[f"{PUSH}/shaft"].set_object(mg.Cylinder(1.0, scene.SHAFT_RADIUS * h), green)
            vis[f"{PUSH}/head"].set_object(head, green)
        vis[ROOT].set_transform(scene.translation(*-self.scene.centre))
        vis["/Cameras/default/rotated/<object>"].set_property("position", scene.camera_position(h))

    # -- frames

    def placements(self, i: int) -> dict[str, np.ndarray]:
        """Scene paths (relative to the viewer root) -> (4, 4) transforms of knot ``i`` (``ReplayScene``)."""
        return self.scene.placements(i)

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
        hold0 = scene.HOLD_START * fps
        keys = [(k, hold0 + t * fps) for k, t in enumerate(self.time)]
        keys = [(0, 0.0), *keys, (self.n_frames - 1, keys[-1][1] + scene.HOLD_END * fps)]
        for k, frame in keys:
            with anim.at_frame(self.vis, frame) as f:
                for path, T in self.placements(k).items():
                    if any(path.startswith(f"{a}/") for a in ARROWS):  # scaled parts: position and scale tracks
                        f[path].set_property("position", "vector3", [float(x) for x in T[:3, 3]])
                        f[path].set_property("scale", "vector3", [float(T[j, j]) for j in range(3)])
                    elif not scene.is_rigid(T):  # a mirrored mesh: rotation, position and scale tracks
                        R, scale = scene.rotation_and_scale(T)
                        f[path].set_transform(R)
                        f[path].set_property("scale", "vector3", [float(x) for x in scale])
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
