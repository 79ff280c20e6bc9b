"""The handling diagrams of the paper (Yeh & Chen 1990, Figs 9 and 15), for :mod:`.paper_figures`.

Plotting only, as the rest of the paper's figures: returns a :class:`matplotlib.figure.Figure`
without touching global matplotlib state; colours from :mod:`jaxmoto.outputs.palette`.
"""

from __future__ import annotations

import math

import numpy as np
from matplotlib.figure import Figure

from .palette import CLASS_COLOURS, CRITICAL_SPEED_COLOURS

__all__ = ["plot_handling_diagram"]

# Critical speed -> (colour, line style, symbol), as the lines marking them in the other figures.
_CRIT_STYLE = {
    "fixed": (CRITICAL_SPEED_COLOURS["fixed"], "--", r"$U_c$"),
    "free_divergence": (CRITICAL_SPEED_COLOURS["free_divergence"], "--", r"$U_c'$"),
    "free_oscillatory": (CRITICAL_SPEED_COLOURS["free_oscillatory"], ":", r"$U_c''$"),
}


def plot_handling_diagram(hd, *, title=None) -> Figure:
    """Handling diagram (Figs 9 and 15) from :func:`jaxmoto.yeh_chen.handling_diagram` data.

    The shaded band is where constant-speed lines are stable: below the U_c line for fixed
    control, between the U_c'' and U_c' lines for free control.  In the linear model the
    characteristic line coincides with the critical-speed line of its own control.

    Parameters
    ----------
    hd : HandlingDiagram
        Diagram data.
    title : str, optional
        Figure title.
    """
    fig = Figure(figsize=(6.4, 5.6), layout="constrained")
    ax = fig.subplots()
    ay = hd.lateral_acceleration
    xmax = float(ay.max())
    top = 1.2 * max(float(np.nanmax(hd.characteristic)), float(np.nanmax(hd.speed_lines[-1])), 1e-3)
    for u, line in zip(hd.speeds, hd.speed_lines, strict=True):
        ax.plot(ay, line, color="0.55", lw=0.8)
        # Label each constant-speed line where it leaves the chart, outside the axes (above the
        # top or right of the right edge), where no other line can cross the label.
        if xmax / u**2 > top:
            ax.text(top * u**2, 1.005 * top, f"U = {u:g} m/s", fontsize=8, color="0.3", ha="center", va="bottom",
                    clip_on=False)  # fmt: skip
        else:
            ax.text(1.005 * xmax, xmax / u**2, f"U = {u:g} m/s", fontsize=8, color="0.3", ha="left",
                    va="center", clip_on=False)  # fmt: skip
    # In the linear model the characteristic line coincides with the critical-speed line of its
    # own control: draw it wide and pale under the (dashed) critical lines so that both show.
    same = [n for n, line in hd.critical_lines.items() if np.allclose(line, hd.characteristic, rtol=1e-9, atol=0)]
    for name, line in hd.critical_lines.items():
        colour, style, label = _CRIT_STYLE[name]
        speed = hd.critical_speeds[name]
        ax.plot(ay, line, color=colour, ls=style, lw=1.4, zorder=3, label=f"{label} = {speed:.2f} m/s")
    lines = hd.critical_lines
    if hd.control == "fixed" and "fixed" in lines:
        # The diagram's criterion is the steady-state (divergence) one: fixed control also loses
        # stability by an oscillation (54.14 m/s for Table 1), which no line of the diagram shows.
        ax.fill_between(ay, 0, lines["fixed"], color=CLASS_COLOURS[0], alpha=0.12,
                        label="stable by the steady-state criterion only (oscillatory losses not shown)")  # fmt: skip
    elif {"free_divergence", "free_oscillatory"} <= set(lines):
        ax.fill_between(ay, lines["free_divergence"], lines["free_oscillatory"], color=CLASS_COLOURS[0],
                        alpha=0.12, label="stable")  # fmt: skip
    label = f"characteristic, P = {hd.P:.3g} s²/m²"
    if same:
        label += f" (under the {' and '.join(_CRIT_STYLE[n][2] for n in same)} line)"
    ax.plot(ay, hd.characteristic, color="tab:blue", lw=5, alpha=0.45, zorder=2, solid_capstyle="butt", label=label)
    if math.isfinite(hd.curvature):
        # Black dash-dot, not green: it is a path, not a stability region like the green shading.
        ax.axhline(hd.curvature, color="k", ls="-.", lw=1,
                   label=f"turn radius R = {1 / hd.curvature:g} m (1/R = {hd.curvature:g} 1/m), met at each speed "
                   "line's turn of that radius")  # fmt: skip
    ax.set_ylim(0, top)
    ax.set_xlim(0, xmax)
    inp = r"r_1\delta + r_2\theta" if hd.control == "fixed" else r"r_3\tau + r_4\theta"
    ax.set_xlabel(r"LATERAL ACCELERATION $U^2/R$ (m/s²);  grey: constant speed U (m/s)")
    ax.set_ylabel(rf"$1/R - ({inp})$ (1/m)")
    fig.legend(loc="outside lower center", ncol=1, fontsize=8)  # one column: long entries fit the width
    fig.suptitle(title or f"Handling diagram of {hd.control} control")
    return fig
