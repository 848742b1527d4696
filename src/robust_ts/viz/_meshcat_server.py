"""A Meshcat server that listens on 127.0.0.1 only.

``meshcat-server`` (meshcat 0.3.2) binds its ZeroMQ socket to ``host`` but its
web server (tornado) to every interface. This module runs the same bridge with
the web server bound to the loopback interface. It is started as a subprocess by
:class:`robust_ts.viz.meshcat.MeshcatServer` and prints ``zmq_url=...`` and
``web_url=...`` on two lines, like ``meshcat-server``. It exits when its parent
process goes away.
"""

from __future__ import annotations

import os
import sys

HOST = "127.0.0.1"


def main() -> None:
    """Serve the Meshcat viewer on 127.0.0.1 until killed or orphaned."""
    import tornado.web
    from meshcat.servers import zmqserver as zs

    class LoopbackApplication(tornado.web.Application):
        def listen(self, port: int, address: str = HOST, **kwargs):  # type: ignore[override]
            return super().listen(port, address=HOST, **kwargs)

    class LoopbackBridge(zs.ZMQWebSocketBridge):
        def make_app(self):
            static = {"path": zs.VIEWER_ROOT, "default_filename": zs.VIEWER_HTML}
            return LoopbackApplication(
                [
                    (r"/static/(.*)", zs.StaticFileHandlerNoCache, static),
                    (r"/", zs.WebSocketHandler, {"bridge": self}),
                ]
            )

    parent = os.getppid()
    bridge = LoopbackBridge(host=HOST)
    print(f"zmq_url={bridge.zmq_url}", flush=True)
    print(f"web_url={bridge.web_url}", flush=True)

    def watch_parent() -> None:
        if os.getppid() != parent:
            bridge.ioloop.stop()

    tornado.ioloop.PeriodicCallback(watch_parent, 1000).start()
    try:
        bridge.run()
    except KeyboardInterrupt:  # pragma: no cover
        pass
    sys.exit(0)


if __name__ == "__main__":
    main()
