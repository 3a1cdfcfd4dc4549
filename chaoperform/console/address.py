"""Where the console listens: "HOST:PORT", ":PORT" or "PORT" (127.0.0.1 unless a host is named; 0 = any free port)."""

from __future__ import annotations

import argparse
import ipaddress
import socket

from chaoperform.errors import InputError

DEFAULT = "127.0.0.1:8765"


def parse_address(text: str) -> tuple[str, int]:
    """(host, port) for --console; argparse.ArgumentTypeError (one line, exit 2) if it is not one."""
    host, sep, port_text = text.rpartition(":")
    host = host.strip("[]") if sep else ""
    try:
        port = int(port_text)
        if not 0 <= port <= 65535:
            raise ValueError
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r}: give HOST:PORT or PORT, with PORT 0..65535") from None
    if not host:
        return "127.0.0.1", port
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if host != "localhost":
            raise argparse.ArgumentTypeError(f"{text!r}: HOST must be an IP address or localhost") from None
    return host, port


def bind(host: str, port: int) -> socket.socket:
    """A listening TCP socket on (host, port); InputError names --console if it cannot be had."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind((host, port))
        sock.listen(64)
    except OSError as err:
        sock.close()
        raise InputError("--console", None, f"cannot listen on {host}:{port} ({err.strerror or err}); "
                         "choose another address or port 0") from None
    return sock
