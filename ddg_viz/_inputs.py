"""Numbers typed into the page, checked before anything runs.

viser's number fields parse what the browser sends and clamp silently ("1e9" became 19, "1.5"
became 1, −3 became 97 elsewhere); a value that is out of range or not of the expected kind is
one clear :class:`~ddg.errors.DdgError` naming the field, the value and what was expected, and
the caller runs nothing.
"""

from __future__ import annotations

import math

from ddg.errors import DdgError


def checked_number(value, label: str, lo: float, hi: float, integer: bool = False) -> float | int:
    """``value`` as a float (or int) in ``[lo, hi]``; DdgError otherwise."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise DdgError(f"{label}: {value!r} is not a number (expected {lo:g} to {hi:g})") from None
    if not math.isfinite(x):
        raise DdgError(f"{label}: {value!r} is not a finite number (expected {lo:g} to {hi:g})")
    if integer and x != int(x):
        raise DdgError(f"{label}: {value!r} is not a whole number (expected {lo:g} to {hi:g})")
    if not lo <= x <= hi:
        raise DdgError(f"{label}: {value!r} is out of range (expected {lo:g} to {hi:g})")
    return int(x) if integer else x


def read_number(handle, label: str, lo: float, hi: float, integer: bool = False):
    """The checked value of a viser number / slider handle (see :func:`checked_number`)."""
    return checked_number(handle.value, label, lo, hi, integer)
