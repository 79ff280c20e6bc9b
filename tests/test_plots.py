"""Legends of the paper's figures: every curve that needs a name has one a reader can see."""

import numpy as np
import pytest
from matplotlib.lines import Line2D

import jaxmoto
from jaxmoto.outputs.paper_figures import paper_figure_objects


@pytest.fixture(scope="module")
def figures():
    return paper_figure_objects(jaxmoto.weir_125cc())


def _curves(ax):
    """Data lines (not axhline/axvline, whose data are in axes coordinates)."""
    return [ln for ln in ax.get_lines() if not np.allclose(np.ptp(np.asarray(ln.get_xdata(), float)), 0)
            and not np.allclose(np.ptp(np.asarray(ln.get_ydata(), float)), 0)]  # fmt: skip


def _visible(ax, line):
    """At least two neighbouring points of the line lie inside the axes limits."""
    x, y = (np.asarray(v, float) for v in line.get_data())
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    inside = (x >= x0) & (x <= x1) & (y >= min(y0, y1)) & (y <= max(y0, y1))
    return bool(np.any(inside[1:] & inside[:-1]))


def test_every_legend_entry_is_named_and_drawn_and_multi_curve_axes_have_a_legend(figures):
    for name, fig in figures.items():
        legends = [lg for lg in [*(ax.get_legend() for ax in fig.axes), *fig.legends] if lg is not None]
        for lg in legends:
            for text, handle in zip(lg.get_texts(), lg.legend_handles, strict=True):
                assert text.get_text() and not text.get_text().startswith("_"), name
                if isinstance(handle, Line2D):
                    # the artist behind the entry is on the chart somewhere
                    owners = [(ax, ln) for ax in fig.axes for ln in ax.get_lines() if ln.get_label() == text.get_text()]
                    assert owners and any(_visible(ax, ln) for ax, ln in owners), (name, text.get_text())
        for ax in fig.axes:
            if len(_curves(ax)) > 1:
                assert ax.get_legend() is not None or fig.legends, name


def test_mode_legends_of_figs_8_and_10(figures):
    def labels(fig):
        return [t.get_text().split(" (")[0] for t in fig.axes[0].get_legend().get_texts()]

    assert {"capsize", "weave", "wobble"} <= set(labels(figures["fig10_free_real_parts"]))
    assert {"roll", "roll-yaw oscillation"} <= set(labels(figures["fig08_fixed_real_parts"]))


def test_survey_figures_share_the_palette_and_keep_their_titles(tmp_path):
    from matplotlib.colors import to_hex

    from jaxmoto.outputs.palette import CLASS_COLOURS, critical_speed_colour
    from jaxmoto.outputs.reader import open_survey
    from jaxmoto.outputs.survey_figures import plot_critical_speed_histograms, plot_critical_speed_maps
    from jaxmoto.survey.run import run_survey
    from jaxmoto.survey.spec import SurveySpec

    # The kernel inputs of test_stream's and test_tally's surveys (consistent H, j, Z1, 12 speeds,
    # eigenvalues stored): the session compiles that kernel once for the three files.
    spec = SurveySpec.from_dict({
        "name": "figs", "model": "yeh_chen_1990", "consistent": ["H", "j", "Z1"], "chunk": 4,
        "speeds": {"start": 1.0, "stop": 40.0, "count": 12},
        "parameters": {"eps": {"min": 0.35, "max": 0.60, "count": 2}, "t": {"min": 0.04, "max": 0.12, "count": 2}},
        "store": {"eigenvalues": True},
    })  # fmt: skip
    res = open_survey(run_survey(spec, tmp_path / "s.h5", progress=False))
    maps = plot_critical_speed_maps(res, "eps", "t")
    assert maps._suptitle.get_text() == "Critical speeds"  # not the title of the last panel
    assert plot_critical_speed_maps(res, "eps", "t", title="T")._suptitle.get_text() == "T"
    hist = plot_critical_speed_histograms(res)
    for k, (ax, name) in enumerate(zip(hist.axes, res.designs["critical_speed"], strict=True)):
        assert to_hex(ax.patches[0].get_facecolor()) == critical_speed_colour(name, k)
    assert CLASS_COLOURS[0] == to_hex("tab:green")  # the figures' colours, in rerun too


def test_one_palette_in_hex_for_matplotlib_and_rgb_for_rerun():
    from matplotlib import colormaps
    from matplotlib.colors import to_rgb

    from jaxmoto.outputs import palette

    tables = [palette.CLASS_COLOURS, palette.STRATEGY_COLOURS, palette.CRITICAL_SPEED_COLOURS, palette.MODE_COLOURS]
    for table in tables:
        for colour in table.values():
            assert palette.rgb(colour) == tuple(round(255 * v) for v in to_rgb(colour))
    assert palette.CLASS_RGB == {k: palette.rgb(v) for k, v in palette.CLASS_COLOURS.items()}
    ramp = palette.speed_colours(5)
    np.testing.assert_array_equal(ramp, np.round(255 * colormaps["viridis"](np.linspace(0, 1, 5))[:, :3]))
    assert palette.critical_speed_colour("fixed") == palette.CRITICAL_SPEED_COLOURS["fixed"]
    assert palette.critical_speed_colour("someone_elses", 1) != palette.critical_speed_colour("someone_elses", 2)
    with pytest.raises(ValueError, match="rrggbb"):
        palette.rgb("tab:red")
