"""Times in a query's parameters (``since=…;until=…``), read one way by every queryable."""

from __future__ import annotations

import datetime as dt

FORMS = "ns since the epoch, seconds before now (negative, or suffixed s: -10s), or an ISO 8601 time"


def when_ns(value: str, now_ns: int) -> int:
    """``value`` as ns since the epoch: a positive number is ns since the epoch; a negative one,
    or one suffixed ``s``, seconds from now; else an ISO 8601 time (UTC unless it says)."""
    v = value.strip()
    try:
        if v.endswith("s"):
            return now_ns + int(float(v[:-1]) * 1e9)
        x = float(v)
        return now_ns + int(x * 1e9) if x <= 0 else int(x)
    except ValueError:
        pass
    try:
        when = dt.datetime.fromisoformat(v)
    except ValueError:
        raise ValueError(f"{value!r}: give {FORMS}") from None
    if when.tzinfo is None:
        when = when.replace(tzinfo=dt.timezone.utc)
    return int(when.timestamp() * 1e9)
