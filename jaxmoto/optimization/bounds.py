"""An optimum set by the speed range rather than by the physics (issue 21).

A survey's quantities exist only inside ``[speeds]``: a design whose boundary lies beyond ``stop``
has no such boundary (NaN), so it is infeasible, and an optimiser that pushes a boundary up ends
just below ``stop`` -- at the range's end, not at a physical optimum.  :func:`speed_range_bound`
recognises this after the fact: a speed quantity (``critical_speed/<name>``), or the stable
interval behind a ``stable_width/<control>``, within :data:`EDGE_FRACTION` of the range of either
end.  It reports, and changes nothing: the remedy is a wider range, which only the user can judge.
"""

from __future__ import annotations

__all__ = ["EDGE_FRACTION", "speed_range_bound"]

#: Within this fraction of ``stop - start`` of an end, a speed counts as at that end (0.2 m/s for
#: 1-40 m/s: an optimiser's last steps toward an end that makes the design infeasible stop closer).
EDGE_FRACTION = 0.005


def speed_range_bound(spec, quantity: str, value: float, stable_intervals: dict) -> str:
    """``""``, or one line saying that ``quantity`` (its ``value`` at the optimum) sits at an end of
    the survey's speed range, which end, and that widening it there is the remedy.

    ``stable_intervals``: control -> [(low, high), ...] m/s of the optimum (the independent route's),
    for a ``stable_width`` quantity: the widest interval is the one that decides its value.
    """
    import math

    lo, hi = float(spec.speeds.start), float(spec.speeds.stop)
    tol = EDGE_FRACTION * (hi - lo)
    kind, _, name = quantity.partition("/")
    if not math.isfinite(value):
        return ""
    if kind == "critical_speed":
        a = b = value
        what = f"{quantity} = {value:.6g} m/s"
    elif kind == "stable_width" and stable_intervals.get(name):
        a, b = max(stable_intervals[name], key=lambda iv: iv[1] - iv[0])
        what = f"{quantity} = {value:.6g} m/s (stable {a:.6g}-{b:.6g} m/s)"
    else:
        return ""
    end = "stop" if b >= hi - tol else "start" if a <= lo + tol else None
    if end is None:
        return ""
    edge = hi if end == "stop" else lo
    return (
        f"{what} reaches the end of the speed range ([speeds] {end} = {edge:g} m/s): the optimum is bounded by "
        f"the speed range, not by the physics; widen [speeds] {end}"
    )
