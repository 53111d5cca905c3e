"""The asyncio tasks and the worker thread one IMC actor owns.

Several actors (and their caller) can share one event loop: an actor cancels only the tasks
it spawned here. A failing periodic or one-shot call is reported and does not end the task.
Heavy calls run in one worker thread per actor, in order, so the loop keeps serving messages.
Where the system allows it (Linux), the worker thread runs at a lower scheduling priority
(``WORKER_NICE``): on a small or busy computer a GP refit then never delays the loop's
References to the vehicle.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import contextlib
import inspect
import logging
import os
import threading
from collections.abc import Awaitable, Callable
from typing import Any

logger = logging.getLogger("auvsampler.imc")

WORKER_NICE = 10
"""How much less the worker thread is scheduled than the event loop (nice increment)."""

OnException = Callable[..., None]
"""Called as ``on_exception(loc=<where>, exc=<exception>)`` (imcpy's actor hook)."""


class ActorTasks:
    """The tasks of one actor: spawned ones, periodic calls waiting for the actor to start,
    and its worker thread."""

    def __init__(self, owner: str, on_exception: OnException) -> None:
        self.owner = owner
        """The actor's system name; tasks are named ``owner:name``."""
        self.on_exception = on_exception
        self.deferred: list[tuple[Callable[[], Any], float, str]] = []
        """(fn, period_s, name) of periodic calls to spawn once the actor runs."""
        self._tasks: set[asyncio.Task[Any]] = set()
        self._executor: concurrent.futures.ThreadPoolExecutor | None = None

    def spawn(self, coro: Awaitable[Any], name: str) -> asyncio.Task[Any]:
        """Run `coro` as a task of this actor on the running loop."""
        task = asyncio.ensure_future(coro)
        task.set_name(f"{self.owner}:{name}")
        self._tasks.add(task)
        task.add_done_callback(self._tasks.discard)
        return task

    def spawn_periodic(self, fn: Callable[[], Any], period_s: float, name: str
                       ) -> asyncio.Task[Any]:
        """Call `fn` (plain or async) every `period_s` seconds of wall time."""
        return self.spawn(self._periodic(fn, period_s), name)

    def spawn_once(self, fn: Callable[[], Any], delay_s: float, name: str) -> asyncio.Task[Any]:
        """Call `fn` (plain or async) once, `delay_s` seconds from now."""
        return self.spawn(self._run_once(fn, delay_s), name)

    def spawn_deferred(self) -> None:
        """Spawn the periodic calls added before the actor ran."""
        for fn, period_s, name in self.deferred:
            self.spawn_periodic(fn, period_s, name)
        self.deferred.clear()

    async def cancel(self, timeout_s: float) -> None:
        """Cancel every task but the current one and wait for them, at most `timeout_s`."""
        current = asyncio.current_task()
        tasks = [t for t in self._tasks if t is not current]
        for task in tasks:
            task.cancel()
        if tasks:
            # bounded: a task that swallows its cancellation must not hang the shutdown
            _, pending = await asyncio.wait(tasks, timeout=timeout_s)
            for task in pending:
                logger.warning("%s: task %s did not stop within %.0f s", self.owner,
                               task.get_name(), timeout_s)
        self._tasks.clear()

    async def run_blocking(self, loop: asyncio.AbstractEventLoop, call: Callable[[], Any]) -> Any:
        """Run `call()` in the actor's worker thread (started on first use) and await it."""
        if self._executor is None:
            self._executor = concurrent.futures.ThreadPoolExecutor(
                max_workers=1, thread_name_prefix=f"{self.owner}-work",
                initializer=lower_thread_priority)
        return await loop.run_in_executor(self._executor, call)

    def shutdown_worker(self) -> None:
        """Stop the worker thread without waiting; queued calls are cancelled."""
        if self._executor is not None:
            self._executor.shutdown(wait=False, cancel_futures=True)

    async def _periodic(self, fn: Callable[[], Any], period_s: float) -> None:
        loop = asyncio.get_running_loop()
        while True:
            t0 = loop.time()
            await self._call(fn)
            await asyncio.sleep(max(0.0, period_s - (loop.time() - t0)))

    async def _run_once(self, fn: Callable[[], Any], delay_s: float) -> None:
        await asyncio.sleep(delay_s)
        await self._call(fn)

    async def _call(self, fn: Callable[[], Any]) -> None:
        """Run a handler (awaiting what it returns); a failing one must not kill the actor."""
        try:
            result = fn()
            if inspect.isawaitable(result):
                await result
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            self.on_exception(loc=getattr(fn, "__qualname__", repr(fn)), exc=exc)


def lower_thread_priority(increment: int = WORKER_NICE) -> None:
    """Lower the calling thread's scheduling priority (Linux schedules threads one by one;
    elsewhere, or without permission, nothing changes)."""
    tid = threading.get_native_id()
    with contextlib.suppress(AttributeError, OSError):
        os.setpriority(os.PRIO_PROCESS, tid, os.getpriority(os.PRIO_PROCESS, tid) + increment)
