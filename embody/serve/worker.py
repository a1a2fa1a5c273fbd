"""One GPU job at a time, a bounded queue behind it.

Why one thread: the model holds the GPU's memory and its kernels serialise anyway; concurrent jobs
would only add memory pressure and make every job slower. Jobs beyond the queue are refused at once
(503 with a retry hint) instead of piling up behind a long utterance.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import threading
from collections.abc import Callable, Iterator
from typing import Any

from embody.serve.limits import Busy


class GpuWorker:
    def __init__(self, queue_size: int):
        self.queue_size = int(queue_size)
        self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1, thread_name_prefix="gpu")
        self._lock = threading.Lock()
        self._jobs = 0  # running + waiting

    @property
    def jobs(self) -> int:
        return self._jobs

    def full(self) -> bool:
        return self._jobs >= 1 + self.queue_size

    def _reserve(self) -> None:
        with self._lock:
            if self._jobs >= 1 + self.queue_size:
                raise Busy(
                    f"server busy: one job running and {self.queue_size} waiting (the queue is full); "
                    "retry later"
                )
            self._jobs += 1

    def _release(self) -> None:
        with self._lock:
            self._jobs -= 1

    def submit(self, fn: Callable[..., Any], *args: Any) -> concurrent.futures.Future:
        """Queue ``fn(*args)``; raises ``Busy`` when the queue is full."""
        self._reserve()

        def job():
            try:
                return fn(*args)
            finally:
                self._release()

        try:
            return self._pool.submit(job)
        except RuntimeError:  # shut down
            self._release()
            raise Busy("server shutting down") from None

    async def run(self, fn: Callable[..., Any], *args: Any) -> Any:
        return await asyncio.wrap_future(self.submit(fn, *args))

    def cancel(self, future: concurrent.futures.Future) -> bool:
        """Drop a job that has not started (its client went away): True if it will never run. A
        running job is stopped by its own cancel flag (``Engine.generate``) and frees its slot then."""
        if future.cancel():
            self._release()  # the job's own ``finally`` never runs for a cancelled future
            return True
        return False

    def stream(self, make: Callable[[], Iterator[Any]], cancel: threading.Event) -> asyncio.Queue:
        """Run the iterator ``make()`` as one job; its items (then ``StopIteration`` or the exception
        it raised) arrive on the returned asyncio queue. ``cancel`` stops it between items."""
        loop = asyncio.get_running_loop()
        out: asyncio.Queue = asyncio.Queue()

        def put(item: Any) -> None:
            loop.call_soon_threadsafe(out.put_nowait, item)

        def job() -> None:
            try:
                for item in make():
                    if cancel.is_set():
                        break
                    put(item)
                put(StopIteration())
            except BaseException as exc:  # noqa: BLE001 - handed to the request, never kills the thread
                put(exc)

        self.submit(job)
        return out

    def shutdown(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)
