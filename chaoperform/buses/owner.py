"""One owner thread per port: every SDK call runs there; callers block on the result with a timeout.

The SDKs are not thread-safe (`is_using` is a plain bool), so a bus hands each transaction to its owner
thread instead of locking around it; a caller that gives up (timeout) gets BusTimeout while the owner
finishes the transaction in the background, and the next call queues behind it.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout
from typing import TypeVar

from chaoperform.buses.base import BusTimeout, PortLost

T = TypeVar("T")


class OwnerThread:
    def __init__(self, name: str, call_timeout_s: float = 5.0) -> None:
        self.name = name
        self.call_timeout_s = call_timeout_s
        self._executor: ThreadPoolExecutor | None = None
        self.busy_s = 0.0          # thread CPU time spent in calls (time.thread_time), for benchmarks

    @property
    def running(self) -> bool:
        return self._executor is not None

    def start(self) -> None:
        if self._executor is None:
            self._executor = ThreadPoolExecutor(1, thread_name_prefix=self.name)

    def stop(self) -> None:
        if self._executor is not None:
            self._executor.shutdown(wait=True)
            self._executor = None

    def call(self, fn: Callable[..., T], *args: object, timeout_s: float | None = None) -> T:
        if self._executor is None:
            raise PortLost(f"{self.name}: bus is not open")
        future = self._executor.submit(self._timed, fn, *args)
        limit = self.call_timeout_s if timeout_s is None else timeout_s
        try:
            return future.result(timeout=limit)
        except FutureTimeout:
            raise BusTimeout(f"{self.name}: bus call did not finish in {limit:g} s") from None

    def _timed(self, fn: Callable[..., T], *args: object) -> T:
        start = time.thread_time()
        try:
            return fn(*args)
        finally:
            self.busy_s += time.thread_time() - start
