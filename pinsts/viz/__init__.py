"""Replay a solution in meshcat: both agents, their CoMs, the ground, a chair and the interaction force.

The only package that imports meshcat, and only where it is used: importing ``pinsts.viz`` loads neither
meshcat, tornado nor zmq (the command line imports ``pinsts.viz`` only when it replays).

- ``scene``: the scene as numbers, no meshcat: colours and sizes, the force arrow (``FORCE_SCALE`` m per
  N), the chair under the first frame's thighs, the scene root's shift, every knot's placements
  (pinocchio, one data per agent);
- ``server``: ``LoopbackServer``, a meshcat server in a thread of this process with both of its sockets
  (the browser's HTTP/websocket one and the ZeroMQ one) on 127.0.0.1 only;
- ``replay``: ``Replay(solution)``, the scene in a live meshcat viewer: ``play()`` streams the motion in
  real time from Python, ``animate()`` hands the browser a looping animation, ``html()`` the page;
- ``export``: ``write_html(solution, path)`` (one self-contained, offline, animated page, written
  atomically), ``screenshot(html, png)`` (headless Chromium), ``find_chromium()``, ``serve(solution)``
  (the live viewer until Ctrl-C; ``pinsts replay`` in ``pinsts.cli``);
- ``curves``: ``figure(solution)``, ``plot_solution(solution, path)`` (``pinsts plot``): joint angles,
  torques per kg of body mass with the URDF limits and the hand force in % of body weight over time;
  ``html_panel``, the same figure inlined below the replay page's scene.

Scene (world frame, z up; meshcat converts to three.js' y-up itself): human blue, robot orange (paper
Fig. 1), a dark sphere at each segment's CoM (a registry robot such as Talos: its URDF's own meshes and
colours, ``scene.ChainPoses``), a light ground slab, a grey chair, and the interaction
force on the human's hand as a red arrow, 1 m per 500 N. The camera looks from -y (the human on the
left, the robot on the right).
"""

from .export import CHROMIUM_FLAGS, find_chromium, screenshot, serve, write_html
from .replay import Replay
from .scene import (
    BACKGROUND_BOTTOM,
    BACKGROUND_TOP,
    CHAIR_COLOR,
    CHAIR_FRONT,
    FORCE_COLOR,
    FORCE_SCALE,
    GROUND_COLOR,
    HEAD_LENGTH,
    HOLD_END,
    HOLD_START,
    ROOT,
    AgentPoses,
    ChainPoses,
    Chair,
    ReplayScene,
)
from .server import DEFAULT_PORT, LOOPBACK, LoopbackServer

__all__ = [
    "BACKGROUND_BOTTOM",
    "BACKGROUND_TOP",
    "CHAIR_COLOR",
    "CHAIR_FRONT",
    "CHROMIUM_FLAGS",
    "DEFAULT_PORT",
    "FORCE_COLOR",
    "FORCE_SCALE",
    "GROUND_COLOR",
    "HEAD_LENGTH",
    "HOLD_END",
    "HOLD_START",
    "LOOPBACK",
    "ROOT",
    "AgentPoses",
    "ChainPoses",
    "Chair",
    "LoopbackServer",
    "Replay",
    "ReplayScene",
    "find_chromium",
    "screenshot",
    "serve",
    "write_html",
]
