"""Callback timing for the timing analysis: off unless a recording is active.

Each system's update or output callback is wrapped with `timed`; while `recording()` is
active every call appends (system name, simulated time, exclusive wall seconds), where
exclusive means the time of nested timed callbacks (an output evaluated upstream, the
render inside the depth sensor's update) is counted for them, not for the caller. When no
recording is active the wrapper costs one global lookup.
"""

from __future__ import annotations

import functools
import time
from contextlib import contextmanager

_records: list | None = None
_stack: list[float] = []  # wall time spent in children of each open call


@contextmanager
def recording():
    """Collects [(name, t_sim, seconds)] of every timed callback inside the block."""
    global _records
    previous, _records = _records, []
    try:
        yield _records
    finally:
        _records = previous


def record(name: str, t_sim: float, seconds: float) -> None:
    if _records is not None:
        _records.append((name, t_sim, seconds))
        if _stack:
            _stack[-1] += seconds


def timed(fn):
    """Decorator for a system method fn(self, context, ...)."""

    @functools.wraps(fn)
    def wrapper(self, context, *args):
        if _records is None:
            return fn(self, context, *args)
        _stack.append(0.0)
        t0 = time.perf_counter()
        try:
            return fn(self, context, *args)
        finally:
            total = time.perf_counter() - t0
            children = _stack.pop()
            _records.append((self.get_name(), context.get_time(), total - children))
            if _stack:
                _stack[-1] += total

    return wrapper
