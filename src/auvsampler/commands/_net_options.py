"""Argument types shared by the commands that talk IMC or TCP on loopback."""

from __future__ import annotations

import argparse


def port(text: str) -> int:
    """A UDP/TCP port number, 0..65535 (0: any free port)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port {value} outside 0..65535")
    return value


def host_port(text: str) -> tuple[str, int]:
    """``[HOST:]PORT``; the host defaults to 127.0.0.1."""
    host, sep, number = text.rpartition(":")
    if not sep:
        host, number = "127.0.0.1", text
    return host or "127.0.0.1", port(number)


def positive(text: str) -> float:
    """A number greater than zero."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value
