"""Figures of one analysed design (``python -m jaxmoto analyze --out DIR``): eigenvalues against
speed with tracked branches (a colour is a mode) and the critical speeds marked, the root locus,
Bode magnitude and phase of every input -> output pair, and the pulse response of each input.

Drawing only: the curves come from :func:`jaxmoto.survey.design_curves.design_curves`.  Uses
matplotlib's object API (no pyplot state), so figures are safe to make in any thread; fixed
margins, not constrained layout, which tripled the time to save a Bode figure.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from .palette import MODE_COLOURS, SPEED_COLORMAP, critical_speed_colour
from .paper_figures import mark_speeds

__all__ = ["write_design_figures"]

_CYCLE = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f")


def _branch_colour(curves, i):
    if curves.branch_names:
        return MODE_COLOURS.get(curves.branch_names[i], _CYCLE[i % len(_CYCLE)]), curves.branch_names[i]
    return _CYCLE[i % len(_CYCLE)], f"branch {i}"


def _eigenvalue_figure(name, curves, critical):
    fig = Figure(figsize=(7.0, 6.0))
    fig.subplots_adjust(left=0.11, right=0.97, bottom=0.08, top=0.88, hspace=0.08)
    re_ax, im_ax = fig.subplots(2, 1, sharex=True)
    seen = set()
    for i in range(curves.eigenvalues.shape[1]):
        colour, label = _branch_colour(curves, i)
        lab = None if label in seen else label
        seen.add(label)
        re_ax.plot(curves.speeds, curves.eigenvalues[:, i].real, color=colour, lw=1.4, label=lab)
        im_ax.plot(curves.speeds, curves.eigenvalues[:, i].imag, color=colour, lw=1.4)
    re_ax.axhline(0.0, color="k", lw=0.6)
    re_ax.set_ylabel("real part (1/s)")
    im_ax.set_ylabel("imaginary part (rad/s)")
    im_ax.set_xlabel("forward speed (m/s)")
    re_ax.set_xlim(curves.speeds[0], curves.speeds[-1])
    marks = [(u, k, critical_speed_colour(k, j), "--") for j, (k, u) in enumerate(critical.items()) if u is not None]
    mark_speeds(re_ax, [m for m in marks if curves.speeds[0] <= m[0] <= curves.speeds[-1]])
    re_ax.legend(fontsize=8, loc="lower left")
    fig.suptitle(f"{name}: eigenvalues, {curves.control} control")
    return fig


def _root_locus_figure(name, curves):
    fig = Figure(figsize=(6.0, 5.0))
    fig.subplots_adjust(left=0.13, right=0.97, bottom=0.1, top=0.92)
    ax = fig.subplots()
    n = curves.eigenvalues.shape[1]
    sc = None
    for i in range(n):
        w = curves.eigenvalues[:, i]
        sc = ax.scatter(w.real, w.imag, c=curves.speeds, cmap=SPEED_COLORMAP, s=4)
    fig.colorbar(sc, ax=ax, label="forward speed (m/s)")
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xlabel("real part (1/s)")
    ax.set_ylabel("imaginary part (rad/s)")
    ax.set_title(f"{name}: root locus, {curves.control} control")
    return fig


def _bode_figure(name, curves, j):
    fr = curves.bode
    n_out = len(fr.outputs)
    height = 1.9 * n_out + 0.8
    fig = Figure(figsize=(8.0, height))
    fig.subplots_adjust(left=0.1, right=0.98, bottom=0.55 / height, top=1 - 0.5 / height, wspace=0.3, hspace=0.15)
    axes = fig.subplots(n_out, 2, sharex=True, squeeze=False)
    hz = fr.omega / (2 * np.pi)
    mag, phase = fr.magnitude, fr.phase_deg
    for s, U in enumerate(fr.speeds):
        colour = _CYCLE[s % len(_CYCLE)]
        for i, out in enumerate(fr.outputs):
            with np.errstate(divide="ignore"):
                axes[i, 0].semilogx(hz, 20 * np.log10(mag[s, :, i, j]), color=colour, label=f"{U:g} m/s")
            axes[i, 1].semilogx(hz, phase[s, :, i, j], color=colour)
            axes[i, 0].set_ylabel(f"{out} (dB)")
            axes[i, 1].set_ylabel(f"{out} phase (deg)")
    axes[-1, 0].set_xlabel("frequency (Hz)")
    axes[-1, 1].set_xlabel("frequency (Hz)")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle(f"{name}: Bode, input {fr.inputs[j]}, {curves.control} control (dB of output unit per input unit)")
    return fig


def _pulse_figure(name, curves):
    inputs = list(curves.pulse)
    height = 2.6 * len(inputs) + 0.6
    fig = Figure(figsize=(7.0, height))
    fig.subplots_adjust(left=0.12, right=0.97, bottom=0.5 / height, top=1 - 0.45 / height, hspace=0.25)
    axes = fig.subplots(len(inputs), 1, squeeze=False)[:, 0]
    for ax, u in zip(axes, inputs, strict=True):
        sim = curves.pulse[u]
        for i, out in enumerate(sim.outputs):
            ax.plot(sim.t, np.asarray(sim.y)[:, i], color=_CYCLE[i % len(_CYCLE)], lw=1.2, label=out)
        ax.set_ylabel(f"response to {u}")
        ax.legend(fontsize=7, ncol=3)
    axes[-1].set_xlabel("time (s)")
    fig.suptitle(f"{name}: unit pulse of each input for 0.1 s at {curves.pulse_speed:g} m/s, {curves.control} control")
    return fig


def write_design_figures(folder, name, curves, critical) -> list[Path]:
    """Write the PNG figures of one design into ``folder`` and return their paths.

    Parameters
    ----------
    folder : path
        Output folder (created).
    name : str
        The design's name (titles).
    curves : list of jaxmoto.survey.design_curves.ControlCurves
        One per control.
    critical : dict
        ``{name: m/s or None}``: the critical speeds marked on the eigenvalue figure.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    paths = []

    def save(fig, stem):
        path = folder / f"{stem}.png"
        fig.savefig(path, dpi=110)
        paths.append(path)

    for c in curves:
        save(_eigenvalue_figure(name, c, critical), f"eigenvalues_{c.control}")
        save(_root_locus_figure(name, c), f"root_locus_{c.control}")
        if c.bode is not None:
            for j, u in enumerate(c.bode.inputs):
                save(_bode_figure(name, c, j), f"bode_{c.control}_{u}")
            save(_pulse_figure(name, c), f"pulse_{c.control}")
    return paths
