"""Matplotlib figures of the paper: Yeh & Chen (1990), Figs 3-15, for one design.

Plotting only: every function takes data computed elsewhere (or computes it through the public
API) and returns a :class:`matplotlib.figure.Figure`; nothing here changes global matplotlib
state (no pyplot), so it works headless.  Colours come from :mod:`jaxmoto.outputs.palette`; the
figures of a survey's results are in :mod:`jaxmoto.outputs.survey_figures`.  Imported lazily:
``import jaxmoto`` does not import matplotlib.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ..yeh_chen.modes import mode_names
from ..yeh_chen.steady import INPUT_UNITS
from .handling_figures import _CRIT_STYLE as _HANDLING_CRIT_STYLE
from .handling_figures import plot_handling_diagram
from .palette import MODE_COLOURS

__all__ = [
    "MODE_COLOURS",
    "mark_speeds",
    "paper_figure_objects",
    "paper_figures",
    "plot_handling_diagram",
    "plot_ratio",
    "plot_real_parts",
    "plot_responses",
]

_INPUT_LABEL = {"delta": r"steer $\delta$", "theta": r"twist $\theta$", "tau": r"torque $\tau$"}
_OUTPUT_LABEL = {
    "curvature": ("Curvature response", r"$(1/R)$ per unit input", "1/m"),
    "roll": ("Roll response", r"$\phi$ per unit input", "rad"),
    "sideslip": ("Lateral response", r"$\beta = v/U$ per unit input", "rad"),
    "steer": ("Steer response", r"$\delta$ per unit input", "rad"),
}
# Critical speed -> (colour, line style, symbol) of the lines marking it (shared with the diagrams).
_CRIT_STYLE = _HANDLING_CRIT_STYLE


def _robust_limit(speeds, ys, critical, margin=1.0):
    """Symmetric y-limit that keeps the curves readable near the poles at critical speeds."""
    keep = np.ones_like(speeds, bool)
    for u in critical.values():
        if np.isfinite(u):
            keep &= np.abs(speeds - u) > margin
    vals = np.concatenate([np.abs(np.asarray(y))[keep] for y in ys])
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return 1.0
    return 1.3 * float(np.percentile(vals, 97)) or 1.0


def _mark_critical(ax, critical, xmax):
    marks = []
    for name, u in critical.items():
        if np.isfinite(u) and u <= xmax:
            colour, style, label = _CRIT_STYLE[name]
            marks.append((u, f"{label} = {u:.2f}", colour, style))
    mark_speeds(ax, marks)


def mark_speeds(ax, marks, fontsize=8):
    """Vertical lines at speeds, each labelled just above the top of the axes, where no curve can
    run through the label; of two close lines the lower speed's label goes to the left of its
    line and the higher one's to the right.

    Parameters
    ----------
    ax : matplotlib.axes.Axes
        The axes, with their x-limits already set.
    marks : list of (float, str, str, str)
        ``(speed, text, colour, line style)`` of each line.
    fontsize : float
        Size of the labels.
    """
    marks = sorted(marks)
    lo, hi = ax.get_xlim()  # set the limits before marking
    span = max(hi - lo, 1e-9)
    for k, (u, text, colour, style) in enumerate(marks):
        ax.axvline(u, color=colour, ls=style, lw=1)
        near_right = k + 1 < len(marks) and marks[k + 1][0] - u < 0.15 * span
        near_left = k > 0 and u - marks[k - 1][0] < 0.15 * span
        ha, text = ("right", f"{text} ") if near_right else ("left", f" {text}") if near_left else ("center", text)
        where, row = (u - lo) / span, 1.01
        # Near an edge a label reaching outward would be cut off by the figure: it reaches inward,
        # a row higher if it was placed beside a close neighbour's label.
        if where < 0.12 and ha != "left":
            ha, text, row = "left", f" {text.strip()}", 1.01 if ha == "center" else 1.07
        elif where > 0.88 and ha != "right":
            ha, text, row = "right", f"{text.strip()} ", 1.01 if ha == "center" else 1.07
        ax.text(u, row, text, color=colour, va="bottom", ha=ha, transform=ax.get_xaxis_transform(),
                fontsize=fontsize, clip_on=False)  # fmt: skip


def _break_at_poles(y, lim):
    """``y`` with a gap where it jumps across a pole (a sign change beyond the visible ``lim``), so
    that no vertical connecting segment is drawn there."""
    y = np.array(y, dtype=float)
    jump = (np.sign(y[1:]) * np.sign(y[:-1]) < 0) & (np.maximum(np.abs(y[1:]), np.abs(y[:-1])) > lim)
    y[1:][jump] = np.nan
    return y


def per_unit(unit: str, per: str) -> str:
    """``unit`` per ``per`` without ambiguity: ``rad/(N m)``, ``1/(m N m)``, ``1/(m rad)``, ``rad/rad``
    (``rad/N m`` would read as rad/N times m)."""
    if unit.startswith("1/"):
        return f"1/({unit[2:]} {per})"
    return f"{unit}/({per})" if " " in per else f"{unit}/{per}"


def plot_responses(speeds, gains, output, *, critical=None, title=None) -> Figure:
    """Steady-state response ``output`` per unit input vs speed (Figs 3-5 and 11-14).

    Parameters
    ----------
    speeds : array
        Speeds, m/s.
    gains : dict
        ``{input: {output: array}}`` as from :func:`jaxmoto.yeh_chen.response_sweep`.
    output : str
        "curvature", "roll", "sideslip" or "steer".
    critical : dict, optional
        Critical speeds to mark, keyed as :func:`jaxmoto.critical_speeds`.
    title : str, optional
        Figure title.
    """
    critical = critical or {}
    speeds = np.asarray(speeds)
    inputs = list(gains)
    name, symbol, unit = _OUTPUT_LABEL[output]
    # Inputs with different units (tau vs theta) get their own panel.
    units = sorted({INPUT_UNITS[i] for i in inputs})
    fig = Figure(figsize=(6.4, 3.2 * len(units)), layout="constrained")
    axes = fig.subplots(len(units), 1, sharex=True, squeeze=False)[:, 0]
    for ax, in_unit in zip(axes, units, strict=True):
        group = [i for i in inputs if INPUT_UNITS[i] == in_unit]
        ys = [np.asarray(gains[i][output]) for i in group]
        lim = _robust_limit(speeds, ys, critical)
        for i, y in zip(group, ys, strict=True):
            y = np.where(np.abs(y) > 50 * lim, np.nan, y)  # break the line at the pole
            ax.plot(speeds, _break_at_poles(y, lim), label=_INPUT_LABEL[i])
        ax.set_ylim(-lim, lim)
        ax.set_xlim(0, speeds.max())
        ax.axhline(0, color="0.6", lw=0.5)
        # A curve can leave the axes well before its pole (Fig. 14 leaves near U_c'', its pole is at
        # U_c'): name the critical speeds where the response really goes to infinity.
        for u in critical.values():
            near = np.abs(speeds - u) < 0.25
            if np.isfinite(u) and near.any() and max(np.nanmax(np.abs(y[near])) for y in ys) > 20 * lim:
                ax.text(u, 0.97, " pole: ±∞", color="0.25", fontsize=7, ha="left", va="top",
                        transform=ax.get_xaxis_transform())  # fmt: skip
        ax.set_ylabel(f"{symbol} ({per_unit(unit, in_unit)})")
        ax.legend(loc="lower left", fontsize=8)
        _mark_critical(ax, critical, speeds.max())
    axes[-1].set_xlabel("SPEED (m/s)")
    fig.suptitle(title or name)
    return fig


def plot_ratio(speeds, ratio, *, ylabel, critical=None, title=None, ylim=None) -> Figure:
    """A response ratio (theta over delta) vs speed (Figs 6 and 7).

    Parameters
    ----------
    speeds : array
        Speeds, m/s.
    ratio : array
        Ratio of the theta response to the delta response (dimensionless).
    ylabel : str
        Axis label.
    critical : dict, optional
        Critical speeds to mark.
    title : str, optional
        Figure title.
    ylim : (float, float), optional
        y-limits; default from the data.
    """
    speeds, ratio = np.asarray(speeds), np.asarray(ratio)
    fig = Figure(figsize=(6.4, 3.6), layout="constrained")
    ax = fig.subplots()
    lim = _robust_limit(speeds, [ratio], critical or {})
    ylim = ylim or (-lim, lim)
    y = np.where(np.abs(ratio) > 50 * lim, np.nan, ratio)
    ax.plot(speeds, _break_at_poles(y, max(map(abs, ylim))))
    ax.axhline(0, color="0.6", lw=0.5)
    ax.set_ylim(*ylim)
    ax.set_xlim(0, speeds.max())
    ax.set_xlabel("SPEED (m/s)")
    ax.set_ylabel(ylabel)
    _mark_critical(ax, critical or {}, speeds.max())
    fig.suptitle(title or "")
    return fig


def plot_real_parts(speeds, eigenvalues, *, modes=None, critical=None, title=None, ylim=(-20.0, 10.0)) -> Figure:
    """Real parts of the eigenvalues vs speed (Figs 8, 10).

    Parameters
    ----------
    speeds : array
        Speeds, m/s.
    eigenvalues : array
        ``(len(speeds), n)`` complex (as :func:`jaxmoto.yeh_chen.eigenvalue_sweep`).
    modes : array of str, optional
        Mode name of each eigenvalue (as :func:`jaxmoto.yeh_chen.modes.mode_names`): the curves
        are then coloured and labelled by mode.  Without it, one line per rank of the real part,
        unlabelled.
    critical : dict, optional
        Critical speeds to mark.
    title : str, optional
        Figure title.
    ylim : (float, float)
        y-limits in 1/s; the fast tyre modes (down to about -700 1/s) are off the chart, as in
        the paper.
    """
    speeds, lam = np.asarray(speeds), np.asarray(eigenvalues)
    fig = Figure(figsize=(6.4, 4.0), layout="constrained")
    ax = fig.subplots()
    order = np.argsort(lam.real, axis=1, kind="stable")
    re = np.take_along_axis(lam.real, order, axis=1)
    if modes is None:
        for k in range(re.shape[1]):
            ax.plot(speeds, re[:, k], lw=1.2)
    else:
        names = np.take_along_axis(np.asarray(modes, dtype=object), order, axis=1)
        hz = np.abs(np.take_along_axis(lam.imag, order, axis=1)) / (2 * np.pi)
        inside = (re >= ylim[0]) & (re <= ylim[1])
        for name in sorted(set(names.ravel()), key=list(MODE_COLOURS).index):
            on = names == name
            seen = on & inside
            # A legend entry only for a mode drawn as a visible segment (two neighbouring points).
            visible = bool(np.any(seen[1:] & seen[:-1]))
            label = name if visible else None
            if visible and np.any(hz[seen] > 0):
                label = f"{name} (up to {hz[seen].max():.1f} Hz)"
            for k in range(re.shape[1]):
                if on[:, k].any():
                    drawn = np.any(seen[1:, k] & seen[:-1, k])  # the label goes on a visible segment
                    ax.plot(speeds, np.where(on[:, k], re[:, k], np.nan), lw=1.4, color=MODE_COLOURS[name],
                            label=label if drawn else None)  # fmt: skip
                    label = None if drawn else label
        ax.legend(loc="upper right", fontsize=8, title="mode (from eigenvectors)", title_fontsize=8)
    ax.axhline(0, color="k", lw=0.8)
    ax.set_ylim(*ylim)
    ax.set_xlim(0, speeds.max())
    ax.set_xlabel("SPEED (m/s)")
    ax.set_ylabel(r"REAL PART OF EIGENVALUES (1/s)")
    _mark_critical(ax, critical or {}, speeds.max())
    fig.suptitle(title or "Real parts of eigenvalues")
    return fig


def paper_figures(p, outdir, *, dpi: int = 120) -> dict[str, Path]:
    """Regenerate Figs 3-15 of Yeh & Chen (1990) for design ``p`` as PNG files in ``outdir``.

    Parameters
    ----------
    p : Params
        The design (Table 1 for the paper's figures).
    outdir : str or Path
        Output folder (created).
    dpi : int
        Resolution of the PNGs.

    Returns
    -------
    dict
        Figure name (``"fig03_fixed_curvature"``, ...) -> path written.
    """
    outdir = Path(outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    paths = {}
    for name, fig in paper_figure_objects(p).items():
        path = outdir / f"{name}.png"
        fig.savefig(path, dpi=dpi)
        paths[name] = path
    return paths


def paper_figure_objects(p) -> dict[str, Figure]:
    """Figs 3-15 of Yeh & Chen (1990) for design ``p``: figure name -> :class:`Figure`.

    Parameters
    ----------
    p : jaxmoto.yeh_chen.Params
        The design (Table 1: :func:`jaxmoto.weir_125cc`).
    """
    from .. import yeh_chen

    crit = yeh_chen.critical_speeds(p)
    fixed_crit = {"fixed": crit["fixed"]}
    free_crit = {k: crit[k] for k in ("free_divergence", "free_oscillatory")}
    U50 = np.linspace(0.5, 50.0, 996)
    U40 = np.linspace(0.5, 40.0, 791)
    U30 = np.linspace(0.5, 30.0, 591)
    gf = _to_numpy(yeh_chen.response_sweep(p, U50, "fixed"))
    gr = _to_numpy(yeh_chen.response_sweep(p, U50, "free"))
    n30 = len(U30)
    figs = {
        "fig03_fixed_curvature": plot_responses(U50, gf, "curvature", critical=fixed_crit,
                                                title="Fig. 3. Curvature response of fixed control"),
        "fig04_fixed_roll": plot_responses(U50, gf, "roll", critical=fixed_crit,
                                           title="Fig. 4. Roll response of fixed control"),
        "fig05_fixed_lateral": plot_responses(U50, gf, "sideslip", critical=fixed_crit,
                                              title="Fig. 5. Lateral response of fixed control"),
        "fig06_fixed_roll_ratio": plot_ratio(
            U30, gf["theta"]["roll"][:n30] / gf["delta"]["roll"][:n30],
            ylabel=r"$\phi_\theta / \phi_\delta$", critical=fixed_crit, ylim=(-1.0, 1.0),
            title="Fig. 6. Signed ratio of the roll responses (twist / steer) of fixed control"),
        "fig07_fixed_lateral_ratio": plot_ratio(
            U50, gf["theta"]["sideslip"] / gf["delta"]["sideslip"],
            ylabel=r"$\beta_\theta / \beta_\delta$", critical=fixed_crit, ylim=(-1.0, 1.0),
            title="Fig. 7. Signed ratio of the lateral responses (twist / steer) of fixed control"),
        "fig08_fixed_real_parts": _real_parts_by_mode(
            p, U50, "fixed", critical=fixed_crit,
            title="Fig. 8. Real parts of eigenvalues of fixed control"),
        "fig09_fixed_handling_diagram": plot_handling_diagram(
            yeh_chen.handling_diagram(p, "fixed", speeds=(10, 20, 30, 40, 50), max_lateral_acceleration=8.0),
            title="Fig. 9. Handling diagram of fixed control"),
        "fig10_free_real_parts": _real_parts_by_mode(
            p, U40, "free", critical=free_crit, ylim=(-6.0, 4.0),
            title="Fig. 10. Real parts of eigenvalues of free control"),
        "fig11_free_curvature": plot_responses(U50, gr, "curvature", critical=free_crit,
                                               title="Fig. 11. Curvature response of free control"),
        "fig12_free_roll": plot_responses(U30, _head(gr, n30), "roll", critical=free_crit,
                                          title="Fig. 12. Roll response of free control"),
        "fig13_free_lateral": plot_responses(U30, _head(gr, n30), "sideslip", critical=free_crit,
                                             title="Fig. 13. Lateral response of free control"),
        "fig14_free_steer": plot_responses(U50, gr, "steer", critical=free_crit,
                                           title="Fig. 14. Steer response of free control"),
        "fig15_free_handling_diagram": plot_handling_diagram(
            yeh_chen.handling_diagram(p, "free", speeds=(4, 6, 8, 10, 20), max_lateral_acceleration=4.0,
                                     curvature=0.05),
            title="Fig. 15. Handling diagram of free control"),
    }  # fmt: skip
    return figs


#: Speeds added between two neighbours of the sweep where real roots meet and become a complex
#: pair (or split): on the plain grid a branch would end one step (0.05 m/s) before the pair it
#: becomes starts, and look as if it changed colour in mid-air.
REFINE_POINTS = 60


def _real_parts_by_mode(p, speeds, control, **kw):
    lam, names = mode_names(p, speeds, control)
    n_real = np.sum(np.abs(lam.imag) <= 1e-9 * np.maximum(1.0, np.abs(lam)), axis=1)
    meet = np.flatnonzero(n_real[1:] != n_real[:-1])
    if meet.size:
        fine = [np.linspace(speeds[i], speeds[i + 1], REFINE_POINTS + 2)[1:-1] for i in meet]
        speeds = np.sort(np.concatenate([np.asarray(speeds, float), *fine]))
        lam, names = mode_names(p, speeds, control)
    return plot_real_parts(speeds, lam, modes=names, **kw)


def _to_numpy(gains):
    return {i: {o: np.asarray(v) for o, v in d.items()} for i, d in gains.items()}


def _head(gains, n):
    return {i: {o: v[:n] for o, v in d.items()} for i, d in gains.items()}
