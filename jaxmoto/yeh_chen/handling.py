"""Handling diagrams (Figs 9 and 15, eqs (14) and (21)) and semi-direct steering (section 5)."""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .._checks import as_float64
from .equations import _checked, _checked_speeds
from .params import Params
from .steady import _curv_jit, _sweep_jit

__all__ = ["HandlingDiagram", "handling_diagram", "semi_direct_steering"]


class HandlingDiagram(NamedTuple):
    """Data of a handling diagram, Figs 9 (fixed) and 15 (free), eqs (14) and (21).

    Abscissa: lateral acceleration ``U^2/R`` (m/s^2).  Ordinate ``y`` (1/m): fixed control
    ``1/R - (r1 delta + r2 theta)``; free control ``1/R - (r3 tau + r4 theta)``.  The vehicle's
    characteristic line is ``y = -P a_y``; a constant-speed line ``y = a_y/U^2`` is the
    curvature of a turn at that speed, so the vertical distance from it to the characteristic
    line is the input needed; the characteristic line is the line of the critical speed
    ``U_c`` (``U_c'``), and speed lines below it (faster) are in the region the paper marks
    stable for fixed control.
    """

    control: str
    lateral_acceleration: np.ndarray  #: (n,) m/s^2
    characteristic: np.ndarray  #: (n,) 1/m, eq (14) or (21)
    speeds: np.ndarray  #: (k,) m/s, the constant-speed lines
    speed_lines: np.ndarray  #: (k, n) 1/m
    critical_speeds: dict  #: {"fixed": U_c[, "free_divergence": U_c', "free_oscillatory": U_c'']}
    critical_lines: dict  #: name -> (n,) 1/m, ``a_y / U_crit^2``
    curvature: float  #: 1/m, the curvature line (horizontal), NaN if not requested
    P: float  #: P1 or P2, s^2/m^2


def handling_diagram(p: Params, control: str, *, speeds=(5.0, 10.0, 20.0, 30.0, 40.0),
                     max_lateral_acceleration: float = 8.0, curvature: float = float("nan"),
                     n: int = 101) -> HandlingDiagram:  # fmt: skip
    """Handling-diagram data (Figs 9 and 15) for one design.

    Parameters
    ----------
    p : Params
        One design.
    control : {"fixed", "free"}
        Which diagram: eq (14) or eq (21).
    speeds : sequence of float
        Speeds (m/s) of the constant-speed lines.
    max_lateral_acceleration : float
        Abscissa range ``[0, max]`` in m/s^2.
    curvature : float
        If given, the curvature line ``y = 1/R`` (1/m) is included.
    n : int
        Points along the abscissa.
    """
    from .stability import critical_speeds  # stability imports this module

    p, _, control = _checked(p, 1.0, control)
    speeds = np.asarray(as_float64(speeds, "speeds"))
    if speeds.ndim != 1 or not np.all(speeds > 0):
        raise ValueError(f"speeds must be a 1-D sequence of positive speeds, got {speeds!r}")
    if not max_lateral_acceleration > 0:
        raise ValueError(f"max_lateral_acceleration must be > 0, got {max_lateral_acceleration}")
    if int(n) < 2:
        raise ValueError(f"n must be >= 2, got {n}")
    cc = _curv_jit(p)
    P = float(cc.P1 if control == "fixed" else cc.P2)
    ay = np.linspace(0.0, float(max_lateral_acceleration), int(n))
    speed_range = (0.1, 1000.0)
    if control == "fixed":
        # Only U_c, a closed form (eq (10)): searching free control for U_c'' would cost seconds.
        Uc = math.sqrt(-1.0 / P) if P < 0 else math.nan
        crit = {"fixed": Uc if speed_range[0] <= Uc <= speed_range[1] else math.nan}
    else:
        crit = critical_speeds(p, speed_range)
    return HandlingDiagram(
        control=control,
        lateral_acceleration=ay,
        characteristic=-P * ay,
        speeds=speeds,
        speed_lines=ay[None, :] / speeds[:, None] ** 2,
        critical_speeds=crit,
        critical_lines={k: ay / u**2 for k, u in crit.items() if np.isfinite(u)},
        curvature=float(curvature),
        P=P,
    )


def semi_direct_steering(p: Params, U) -> dict:
    """Section 5: free control with tau = 0 and the twist theta the only input.

    Parameters
    ----------
    p : Params
        One design.
    U : float or array
        Forward speed(s), m/s (> 0).

    Returns
    -------
    dict
        ``"curvature"``, ``"roll"``, ``"sideslip"``, ``"steer"``: gains per rad of theta at
        each speed; ``"right_turn_theta_sign"``: +1 where a positive (clockwise) twist turns
        right, -1 where a right turn needs a counter-clockwise twist (the paper: below U_c').
    """
    U = as_float64(U, "U")
    p, speeds, _ = _checked_speeds(p, U.reshape(-1), "free")
    gains = {k: v.reshape(U.shape) for k, v in _sweep_jit(p, speeds, control="free")["theta"].items()}
    gains["right_turn_theta_sign"] = jnp.sign(gains["curvature"]).astype(jnp.int8)
    return gains
