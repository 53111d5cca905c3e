"""How an IMC actor's mission is ended from outside: cleanly when asked (thread-safe), on SIGINT
or SIGTERM and when the mission time is over; at once when aborted (thread-safe, or a second
signal), as if the process died, leaving its log to resume from."""

from __future__ import annotations

import asyncio
import logging
import signal
import threading
from typing import Any

from auvsampler.imc import LoopbackActor

logger = logging.getLogger("auvsampler.actor")


class MissionControl:
    """The end of one actor's mission, on the event loop of its ``link``."""

    def __init__(self, link: LoopbackActor) -> None:
        self.link = link
        self.stop_reason: str | None = None
        """Why the mission ends (the first reason asked); None while it runs."""
        self._finish_event: asyncio.Event | None = None
        self._task: asyncio.Task[Any] | None = None
        self._signals: list[int] = []
        self._signal_count = 0

    def begin(self) -> None:
        """In the mission's task, once the link runs: from now on it can be ended."""
        self._task = asyncio.current_task()
        self._finish_event = asyncio.Event()

    def finish_requested(self) -> bool:
        return self._finish_event is not None and self._finish_event.is_set()

    async def wait_finish(self) -> None:
        """Until the end of the mission is asked."""
        assert self._finish_event is not None
        await self._finish_event.wait()

    def request_finish(self, reason: str = "stopped") -> None:
        """End the mission cleanly (thread-safe), as SIGINT does."""

        def _set() -> None:
            if self.stop_reason is None:
                self.stop_reason = reason
            if self._finish_event is not None:
                self._finish_event.set()

        self.link.run_on_loop(_set)

    def abort(self) -> None:
        """Stop at once without the clean end (thread-safe): as if the process died."""
        loop, task = self.link.loop, self._task
        if loop is None or task is None:
            return
        loop.call_soon_threadsafe(task.cancel)

    # -- signals ------------------------------------------------------------------------------
    def install_signals(self) -> None:
        """SIGINT and SIGTERM end the mission (again: abort it); in the main thread only."""
        if threading.current_thread() is not threading.main_thread():
            return
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            try:
                loop.add_signal_handler(sig, self._on_signal, sig)
                self._signals.append(sig)
            except (NotImplementedError, RuntimeError):
                pass

    def remove_signals(self) -> None:
        loop = asyncio.get_running_loop()
        for sig in self._signals:
            loop.remove_signal_handler(sig)
        self._signals = []

    def _on_signal(self, sig: int) -> None:
        self._signal_count += 1
        name = signal.Signals(sig).name
        system = self.link.system_name
        if self._signal_count == 1:
            logger.warning("%s: %s: ending the mission (again to abort)", system, name)
            self.request_finish(f"interrupted ({name})")
        else:
            logger.warning("%s: %s again: aborting (resume with --resume)", system, name)
            self.abort()
