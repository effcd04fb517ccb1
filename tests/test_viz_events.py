"""viser's message buffers are woken from callback threads: the wake-up must not walk the
event's waiter deque off the event-loop thread (the 8-page soak's "deque mutated during
iteration"), and must still wake every waiter."""

from __future__ import annotations

import asyncio
import collections
import threading

import pytest
from test_viz_session import free_port

from ddg_viz._viser_events import LoopEvent, install


class _Watched(collections.deque):
    """A waiter deque that records the threads iterating it."""

    def __init__(self, *a) -> None:
        super().__init__(*a)
        self.iterated_by: set[int] = set()

    def __iter__(self):
        self.iterated_by.add(threading.get_ident())
        return super().__iter__()


def _set_from_another_thread(make_event, waiters: int = 6) -> tuple[set[int], int, int]:
    """Start ``waiters`` tasks waiting on an event in a loop thread, set it from this thread;
    return (threads that iterated the waiters, the loop thread, how many waiters woke)."""
    loop = asyncio.new_event_loop()
    ready, woke = threading.Event(), []
    box: dict = {}

    async def main() -> None:
        ev = box["ev"] = make_event(loop)
        ev._waiters = _Watched()
        tasks = [asyncio.create_task(ev.wait()) for _ in range(waiters)]
        while len(ev._waiters) < waiters:
            await asyncio.sleep(0.001)
        ready.set()
        done, _ = await asyncio.wait(tasks, timeout=5.0)
        woke.append(len(done))

    th = threading.Thread(target=lambda: loop.run_until_complete(main()))
    th.start()
    assert ready.wait(5.0)
    box["ev"].set()
    assert box["ev"].is_set()  # at once, for viser's synchronous readers
    th.join(10.0)
    loop_ident = th.ident
    loop.close()
    return box["ev"]._waiters.iterated_by, loop_ident, woke[0]


def test_stock_event_walks_its_waiters_from_the_setting_thread():
    """The hazard itself: asyncio.Event.set iterates the waiters in the caller's thread."""
    threads, loop_ident, woke = _set_from_another_thread(lambda loop: asyncio.Event())
    assert threading.get_ident() in threads and woke == 6


def test_loop_event_wakes_every_waiter_from_the_loop_thread_only():
    threads, loop_ident, woke = _set_from_another_thread(LoopEvent)
    assert threads == {loop_ident}
    assert woke == 6


def test_loop_event_set_on_a_closed_loop_is_quiet():
    loop = asyncio.new_event_loop()
    ev = LoopEvent(loop)
    loop.close()
    ev.set()
    assert ev.is_set()


def test_the_viewer_server_buffers_use_loop_events():
    viser = pytest.importorskip("viser")
    install()
    install()  # idempotent
    server = viser.ViserServer(host="127.0.0.1", port=free_port(), verbose=False)
    try:
        buf = server._websock_server.get_message_buffer()
        assert isinstance(buf.message_event, LoopEvent)
        assert isinstance(buf.flush_event, LoopEvent)
    finally:
        server.stop()
