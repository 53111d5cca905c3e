"""Futures awaiting received IMC messages: what `LoopbackActor.wait_for` hands out."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

import imcpy


class MessageWaiters:
    """Futures each waiting for the next message of a type that satisfies a predicate."""

    def __init__(self) -> None:
        self._waiting: list[tuple[type, Callable[[Any], bool] | None, asyncio.Future[Any]]] = []

    def __bool__(self) -> bool:
        return bool(self._waiting)

    def add(self, msg_type: type, predicate: Callable[[Any], bool] | None,
            fut: asyncio.Future[Any]) -> None:
        """Resolve `fut` with the next message of `msg_type` for which `predicate` holds."""
        self._waiting.append((msg_type, predicate, fut))

    def resolve(self, msg: imcpy.Message) -> None:
        """Hand `msg` to the futures waiting for it (a failing predicate fails its future)."""
        keep = []
        for msg_type, predicate, fut in self._waiting:
            if fut.done():
                continue
            if isinstance(msg, msg_type):
                try:
                    hit = predicate is None or bool(predicate(msg))
                except Exception as exc:
                    fut.set_exception(exc)
                    continue
                if hit:
                    fut.set_result(msg)
                    continue
            keep.append((msg_type, predicate, fut))
        self._waiting = keep

    def cancel_all(self) -> None:
        """Cancel every future still waiting."""
        for _, _, fut in self._waiting:
            if not fut.done():
                fut.cancel()
        self._waiting.clear()
