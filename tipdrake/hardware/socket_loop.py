"""The lifecycle both loopback emulators share: one UDP socket served by one daemon thread
running `_run` until `stop()`, which joins the thread and closes the socket; and free
loopback ports for a dry run's links."""

from __future__ import annotations

import socket
import threading


def free_udp_ports(n: int) -> list[int]:
    """n UDP ports on 127.0.0.1 that the system has just handed out (bound together, so
    distinct, then released for the links to bind)."""
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    for s in socks:
        s.bind(("127.0.0.1", 0))
    ports = [s.getsockname()[1] for s in socks]
    for s in socks:
        s.close()
    return ports


class SocketLoop:
    """Base for a UDP peer with a background loop; subclasses set `_sock` and define `_run`
    (which must return soon after `self._stop` is set)."""

    thread_name = "socket-loop"
    _sock: socket.socket

    def _init_loop(self) -> None:
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    @property
    def local_address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError(f"{self.thread_name} already started")
        self._thread = threading.Thread(target=self._run, name=self.thread_name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)
            self._thread = None
        self._sock.close()

    def _run(self) -> None:  # pragma: no cover - always overridden
        raise NotImplementedError
