"""OSC cues over UDP (python-osc ThreadingOSCUDPServer), friendly to QLab Network cues and TouchOSC.

Addresses, under /chaoperform:
  /tempo f            tempo in the show's unit (keyframes per minute, or BPM when the show sets bpm)
  /tempo/fader f      0..1 swept over the show's tempo range (a TouchOSC fader)
  /perturb [f]        jump to a new initial condition near the attractor; f = size (default: the show's)
  /system s           switch chaotic system (lorenz, rossler, ...)
  /piece s            switch to another piece of the show
  /hold /freeze /resume /original /stop /rearm   triggers
  /status             replies to the sender: /chaoperform/status phase t piece keyframe tempo inserted
A trigger whose first argument is 0 is ignored: that is a TouchOSC button being released.
"""

from __future__ import annotations

import threading
from collections.abc import Callable

from pythonosc.dispatcher import Dispatcher
from pythonosc.osc_server import ThreadingOSCUDPServer

from chaoperform.errors import InputError
from chaoperform.live.cues.base import CUE_VALUES, CueBoard, make_cue
from chaoperform.show import TempoSpec

PREFIX = "/chaoperform"


def osc_dispatcher(board: CueBoard, tempo: TempoSpec,
                   status: Callable[[], tuple | None] | None = None) -> Dispatcher:
    """The address map: each handler only posts a cue; /status answers with `status()` when given."""
    dispatcher = Dispatcher()

    def source(client: tuple) -> str:
        return f"osc {client[0]}:{client[1]}"

    def handler(name: str):
        kind = CUE_VALUES[name]

        def handle(client: tuple, address: str, *args: object) -> None:
            if kind is None:
                if args and isinstance(args[0], (int, float)) and not args[0]:
                    return
                board.post(make_cue(name, None, source(client)))
            elif args:
                board.post(make_cue(name, args[0], source(client)))
            elif name == "perturb":
                board.post(make_cue(name, None, source(client)))
        return handle

    def fader(client: tuple, address: str, *args: object) -> None:
        if args and isinstance(args[0], (int, float)):
            lo, hi = tempo.range
            board.post(make_cue("tempo", lo + min(max(float(args[0]), 0.0), 1.0) * (hi - lo), source(client)))

    for name in CUE_VALUES:
        dispatcher.map(f"{PREFIX}/{name}", handler(name), needs_reply_address=True)
    dispatcher.map(f"{PREFIX}/tempo/fader", fader, needs_reply_address=True)
    def report(address: str, *args: object) -> tuple | None:
        values = status() if status is not None else None
        return (f"{PREFIX}/status", *values) if values else None

    dispatcher.map(f"{PREFIX}/status", report)
    return dispatcher


class OscInput:
    """A UDP OSC server on (host, port) in its own thread; port 0 picks a free one (see `.port`)."""

    def __init__(self, board: CueBoard, tempo: TempoSpec, host: str = "127.0.0.1", port: int = 9000) -> None:
        self.status: Callable[[], tuple] | None = None      # set once the runtime exists
        try:
            self.server = ThreadingOSCUDPServer((host, port), osc_dispatcher(board, tempo, self._status))
        except OSError as err:
            raise InputError("osc.port", None, f"cannot listen on UDP {host}:{port} ({err.strerror}); "
                             "choose another with --osc-port") from None
        self.server.daemon_threads = True
        self.host, self.port = self.server.server_address[:2]
        self.description = f"OSC udp://{self.host}:{self.port}{PREFIX}/..."
        self._thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.1},
                                        name="osc", daemon=True)

    def _status(self) -> tuple | None:
        return self.status() if self.status is not None else None

    def start(self) -> None:
        self._thread.start()

    def close(self) -> None:
        if self._thread.is_alive():
            self.server.shutdown()
        self.server.server_close()
