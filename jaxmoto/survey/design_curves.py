"""The curves behind ``analyze --out``'s figures of one design (computation only; the figures are
drawn by :mod:`jaxmoto.outputs.design_figures`): eigenvalues over speed with branches tracked and
named, Bode gains of every input -> output pair, and the response to a short pulse of each input.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..core.modes import modes, track_branches
from ..core.response import frequency_response, io_names, simulate
from .analyze import Design

__all__ = ["ControlCurves", "design_curves"]

#: Frequencies of the Bode plots, rad/s (0.1-100 rad/s: 0.016-16 Hz, the handling range).
OMEGA = np.logspace(-1, 2, 300)

#: The pulse: each input at 1 (its unit: N m or rad) for PULSE_S seconds, then 0, over PULSE_T.
PULSE_S, PULSE_T, PULSE_STEP = 0.1, 5.0, 0.005


@dataclasses.dataclass(frozen=True)
class ControlCurves:
    """Curves of one control.  ``eigenvalues`` (S, n) with column ``i`` one tracked branch,
    ``names`` (S, n) the model's names (or None), ``branch_names`` the most frequent name of each
    branch; ``bode`` a :class:`jaxmoto.FrequencyResponse` at the ``at`` speeds (None without
    inputs); ``pulse`` a :class:`jaxmoto.Simulation` per input at ``pulse_speed``."""

    control: str
    speeds: np.ndarray
    eigenvalues: np.ndarray
    names: np.ndarray | None
    branch_names: tuple[str, ...]
    bode: object
    pulse_speed: float
    pulse: dict


def design_curves(design: Design, speeds, at) -> list[ControlCurves]:
    """Curves of every control of one (valid) design.

    Parameters
    ----------
    design : jaxmoto.survey.analyze.Design
        The design.
    speeds : (start, stop, count)
        Speed grid of the eigenvalue curves, m/s.
    at : sequence of float
        Speeds of the Bode plots, m/s; the pulse responses use the first (default: mid-range).
    """
    model, p = design.model, design.p
    lo, hi, count = speeds
    grid = np.linspace(lo, hi, int(count))
    at = [float(u) for u in at] or [0.5 * (lo + hi)]
    out = []
    for control in model.controls:
        m = modes(model, p, grid, control)
        perm = track_branches(m.eigenvalues)
        w = np.take_along_axis(m.eigenvalues, perm, axis=1)
        names = None if m.names is None else np.take_along_axis(m.names, perm, axis=1)
        branch = tuple(_most_frequent(names[:, i]) for i in range(w.shape[1])) if names is not None else ()
        inputs = io_names(model, control)[0]
        bode, pulse = None, {}
        if inputs:
            bode = frequency_response(model, p, np.asarray(at), OMEGA, control=control)
            t = np.arange(0.0, PULSE_T + PULSE_STEP / 2, PULSE_STEP)
            for u in inputs:
                pulse[u] = simulate(model, p, at[0], t, {u: (t < PULSE_S - 1e-12).astype(float)}, control=control)
        out.append(ControlCurves(control, grid, w, names, branch, bode, at[0], pulse))
    return out


def _most_frequent(names) -> str:
    values, counts = np.unique(np.asarray(names, dtype=str), return_counts=True)
    return str(values[np.argmax(counts)])
