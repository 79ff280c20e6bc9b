"""The one palette of jaxmoto's pictures: matplotlib figures and the rerun stream alike.

Every colour is defined once here, as a hex string (what matplotlib takes); :func:`rgb` turns it
into the 8-bit RGB triple rerun takes.  The colours are matplotlib's ``tab10``:

* stability classes (:data:`CLASS_COLOURS`, keyed by :class:`jaxmoto.StabilityClass` code, and
  ``-2`` = not computed yet, :data:`jaxmoto.outputs.schema.CLASS_UNSET`): stable green,
  divergent red, oscillatory blue, both purple, invalid grey, not computed black;
* strategy cases (:data:`STRATEGY_COLOURS`, keyed by :class:`jaxmoto.yeh_chen.StrategyCase` code);
* critical speeds (:data:`CRITICAL_SPEED_COLOURS`, keyed by name: the lines marking them in the
  paper's figures, the bars of their histograms in the survey figures and the rerun stream);
* the modes named from eigenvectors (:data:`MODE_COLOURS`, :func:`jaxmoto.yeh_chen.modes.mode_names`);
* Sobol indices (:data:`SOBOL_COLOURS`: first order ``S1`` blue, total ``ST`` orange);
* speed (:data:`SPEED_COLORMAP`, :func:`speed_colours`: dark blue at the lowest to yellow at the
  highest; also the colour scale of the critical-speed maps).

Importing this module imports nothing beyond NumPy; :func:`speed_colours` loads matplotlib's
colormap when it is called.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "CLASS_COLOURS",
    "CLASS_RGB",
    "CRITICAL_SPEED_COLOURS",
    "MODE_COLOURS",
    "SOBOL_COLOURS",
    "SPEED_COLORMAP",
    "STRATEGY_COLOURS",
    "class_colors",
    "critical_speed_colour",
    "rgb",
    "speed_colours",
]

#: Stability class code -> colour; -2 is "not computed yet" (jaxmoto.outputs.schema.CLASS_UNSET).
CLASS_COLOURS = {
    -2: "#000000",  # not computed: black
    -1: "#7f7f7f",  # invalid: grey
    0: "#2ca02c",  # stable: green
    1: "#d62728",  # divergent: red
    2: "#1f77b4",  # oscillatory: blue
    3: "#9467bd",  # both: purple
}
#: Strategy case code (section 4.5; jaxmoto.yeh_chen.closed_forms.STRATEGY_CODES) -> colour.
STRATEGY_COLOURS = {0: "#2ca02c", 1: "#ff7f0e", 2: "#1f77b4", 3: "#bcbd22", 4: "#e377c2", 5: "#8c564b", -1: "#7f7f7f"}
#: Critical speed name -> colour (Yeh & Chen: U_c, U_c', U_c''; Whipple: weave, capsize).
#: U_c is brown, not black, so that its bars show on rerun's dark background too.
CRITICAL_SPEED_COLOURS = {
    "fixed": "#8c564b",
    "free_divergence": "#d62728",
    "free_oscillatory": "#9467bd",
    "weave": "#1f77b4",
    "capsize": "#d62728",
}
#: Colours of the modes named by :func:`jaxmoto.yeh_chen.modes.mode_names`.
MODE_COLOURS = {
    "capsize": "#d62728",
    "weave": "#1f77b4",
    "wobble": "#2ca02c",
    "roll": "#d62728",
    "roll-yaw oscillation": "#1f77b4",
    "yaw/sideslip": "#ff7f0e",
    "other real": "#737373",
    "caster": "#8c564b",  # the Whipple bicycle's (jaxmoto.whipple.model.name_modes)
}
#: Bars of the Sobol-index figure (:mod:`jaxmoto.outputs.sensitivity_figures`).
SOBOL_COLOURS = {"S1": "#1f77b4", "ST": "#ff7f0e"}
#: matplotlib colormap of speed (root loci in rerun) and of the critical-speed maps.
SPEED_COLORMAP = "viridis"
# Critical speeds of other models, by their position in the model's list.
_CYCLE = ("#ff7f0e", "#1f77b4", "#9467bd", "#2ca02c", "#d62728")


def rgb(colour: str) -> tuple[int, int, int]:
    """The 8-bit RGB triple of a ``"#rrggbb"`` colour of this palette.

    Parameters
    ----------
    colour : str
        ``"#rrggbb"``.
    """
    if not (isinstance(colour, str) and len(colour) == 7 and colour[0] == "#"):
        raise ValueError(f"expected a '#rrggbb' colour, got {colour!r}")
    return tuple(int(colour[k : k + 2], 16) for k in (1, 3, 5))


#: Class code -> RGB (uint8 values) of :data:`CLASS_COLOURS`: the rerun map pixels.
CLASS_RGB = {code: rgb(c) for code, c in CLASS_COLOURS.items()}
_LUT = np.array([CLASS_RGB[c] for c in range(-2, 4)], dtype=np.uint8)


def class_colors(codes) -> np.ndarray:
    """RGB colours (uint8, shape ``codes.shape + (3,)``) of class codes, per :data:`CLASS_RGB`.

    Parameters
    ----------
    codes : array of int
        :class:`jaxmoto.StabilityClass` codes (-1 .. 3), or -2 for "not computed".
    """
    codes = np.asarray(codes, dtype=np.int64)
    if codes.size and (codes.min() < -2 or codes.max() > 3):
        raise ValueError(f"class codes must lie in -2..3, got {codes.min()}..{codes.max()}")
    return _LUT[codes + 2]


def critical_speed_colour(name: str, index: int = 0) -> str:
    """Colour of the critical speed ``name``; one of a fixed cycle, by ``index``, for other names.

    Parameters
    ----------
    name : str
        A critical speed name (``model.critical_speed_names``).
    index : int
        Its position in the model's list: picks the colour of a name this palette does not know.
    """
    return CRITICAL_SPEED_COLOURS.get(name, _CYCLE[index % len(_CYCLE)])


def speed_colours(n: int) -> np.ndarray:
    """``n`` RGB colours (uint8, ``(n, 3)``) evenly along :data:`SPEED_COLORMAP`, lowest speed first.

    Parameters
    ----------
    n : int
        Number of speeds.
    """
    import matplotlib

    rgba = matplotlib.colormaps[SPEED_COLORMAP](np.linspace(0.0, 1.0, n))
    return np.round(255 * rgba[:, :3]).astype(np.uint8)
