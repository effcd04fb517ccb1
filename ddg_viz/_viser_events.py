"""Thread-safe wake-ups for viser's message buffers.

viser (1.1) queues a message from whatever thread updates a handle, and ``AsyncMessageBuffer.push``
then calls ``asyncio.Event.set()`` on the buffer's ``message_event`` from that thread, as well as
through ``call_soon_threadsafe``. ``asyncio.Event.set`` iterates the event's deque of waiting
futures, while the event-loop thread adds and removes waiters (every connected page's window loop
waits on the same broadcast buffer); when both happen at once the updating thread gets
``RuntimeError: deque mutated during iteration`` (the 8-page soak test met it in CI, in a page's
callback thread, after its message had been queued).

:func:`install` makes every message buffer created afterwards use :class:`LoopEvent`: its
``set()`` from a foreign thread marks the event set at once (``is_set()`` is true immediately, as
viser's synchronous readers expect) and wakes the waiters on the loop thread, where the waiter
deque is only ever touched. Called from the loop thread it is ``asyncio.Event.set``. Waking is
unconditional on the loop: a waiter that registered after the foreign ``set`` but before the
wake-up is woken too, so no wake-up is lost."""

from __future__ import annotations

import asyncio
import functools

_INSTALLED = "_ddg_loop_events"


class LoopEvent(asyncio.Event):
    """An ``asyncio.Event`` bound to ``loop`` whose ``set()`` is safe from any thread."""

    def __init__(self, loop: asyncio.AbstractEventLoop) -> None:
        super().__init__()
        self._owner = loop

    def set(self) -> None:
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is self._owner:
            super().set()
            return
        self._value = True
        try:
            self._owner.call_soon_threadsafe(self._wake)
        except RuntimeError:  # the loop is closed: nobody is left waiting
            pass

    def _wake(self) -> None:
        for fut in list(self._waiters):
            if not fut.done():
                fut.set_result(True)


def install() -> None:
    """Give viser's message buffers :class:`LoopEvent`s (once per process; idempotent)."""
    from viser.infra import _async_message_buffer as amb

    cls = amb.AsyncMessageBuffer
    if getattr(cls, _INSTALLED, False):
        return
    original = cls.__init__

    @functools.wraps(original)
    def __init__(self, *args, **kwargs) -> None:
        original(self, *args, **kwargs)
        self.message_event = LoopEvent(self.event_loop)
        self.flush_event = LoopEvent(self.event_loop)

    cls.__init__ = __init__
    setattr(cls, _INSTALLED, True)
