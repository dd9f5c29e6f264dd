"""A meshcat server on loopback: meshcat 0.3.2's ZeroMQ/websocket bridge with both sockets on 127.0.0.1.

``LoopbackServer`` runs the bridge in a daemon thread of this process. meshcat's own ``Visualizer()``
would start a server whose websocket listens on every interface; this one binds the browser's
HTTP/websocket socket and the ZeroMQ socket to 127.0.0.1 only.

meshcat, tornado and zmq are imported when a server starts (``_bridge_class``), not with this module.
"""

from __future__ import annotations

import asyncio
import functools
import socket
import threading
import warnings
from typing import Self

from ..errors import PinstsError

LOOPBACK = "127.0.0.1"
DEFAULT_PORT = 7000  # meshcat's usual web port; the live viewer falls back to a free port if taken
START_TIMEOUT = 30.0  # s, for the server thread to bind its sockets
STOP_TIMEOUT = 10.0  # s, for it to finish once asked to stop


@functools.cache
def _bridge_class():
    """The ``LoopbackBridge`` class, a subclass of meshcat's ``ZMQWebSocketBridge`` (made on first use:
    it imports meshcat, tornado and zmq)."""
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
        self._ready.wait(START_TIMEOUT)
        if self._error is not None:
            if isinstance(self._error, OSError):
                raise PinstsError(f"cannot serve meshcat on {LOOPBACK}:{port}: {self._error.strerror}")
            raise self._error
        if self._bridge is None:
            raise PinstsError(f"the meshcat server did not start within {START_TIMEOUT:g} s")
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
            self._thread.join(STOP_TIMEOUT)

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def free_or_default_port(port: int | None) -> int:
    """``port`` if given; else meshcat's usual 7000 when it is free on loopback, else 0 (any)."""
    if port is not None:
        return port
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        try:
            probe.bind((LOOPBACK, DEFAULT_PORT))
        except OSError:
            return 0
    return DEFAULT_PORT
