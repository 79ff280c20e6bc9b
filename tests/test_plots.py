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


def test_survey_figures_share_the_palette_and_keep_their_titles(stream_survey, tmp_path):
    from matplotlib.colors import to_hex

    from jaxmoto.outputs.palette import CLASS_COLOURS, critical_speed_colour
    from jaxmoto.outputs.reader import open_survey
    from jaxmoto.outputs.survey_figures import plot_critical_speed_histograms, plot_critical_speed_maps
    from jaxmoto.survey.run import run_survey
    from jaxmoto.survey.spec import SurveySpec

    # test_stream's kernel (conftest's stream_survey), on a 2 x 2 grid at the default damper
    spec = SurveySpec.from_dict(stream_survey(name="figs", overrides={}, parameters={
        "eps": {"min": 0.35, "max": 0.60, "count": 2}, "t": {"min": 0.04, "max": 0.12, "count": 2}}))  # fmt: skip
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


# -- issue 21: what a motorcycle engineer reads off the figures ---------------------------------


def test_units_per_torque_are_unambiguous(figures):
    labels = [ax.get_ylabel() for name in ("fig11_free_curvature", "fig14_free_steer") for ax in figures[name].axes]
    assert any("rad/(N m)" in t for t in labels) and any("1/(m N m)" in t for t in labels), labels
    assert not any("/N m" in t or "1/m/" in t for t in labels), labels


def test_ratio_titles_say_signed_and_the_handling_diagrams_say_what_they_shade(figures):
    for name in ("fig06_fixed_roll_ratio", "fig07_fixed_lateral_ratio"):
        assert "Signed ratio" in figures[name]._suptitle.get_text()
    fixed = [t.get_text() for lg in figures["fig09_fixed_handling_diagram"].legends for t in lg.get_texts()]
    assert any("steady-state criterion" in t for t in fixed), fixed
    from matplotlib.colors import to_hex

    ax = figures["fig15_free_handling_diagram"].axes[0]
    (line,) = [ln for ln in ax.get_lines() if ln.get_label().startswith("turn radius R = 20 m")]
    assert to_hex(line.get_color()) == "#000000"  # not green, the colour of the stable shading


def test_fig_14_names_its_pole_at_u_c_prime_only(figures):
    crit = jaxmoto.critical_speeds(jaxmoto.weir_125cc())
    for ax in figures["fig14_free_steer"].axes:
        poles = [t.get_position()[0] for t in ax.texts if "pole" in t.get_text()]
        assert poles == [pytest.approx(crit["free_divergence"])], poles


def _fake_result(n=4, case=None, speeds_crit=None):
    """A 2 x 2 grid over rake (rad) and trail, enough for the survey figures (no kernel)."""
    from types import SimpleNamespace

    eps, t = np.meshgrid([0.4, 0.5], [0.06, 0.08])
    speeds = np.linspace(1.0, 40.0, 30)
    lam = np.stack([-1.0 - speeds / 10, -2.0 + speeds / 20]).T[None].repeat(n, 0) + 0j
    lam[..., 0] += 3j
    crit = speeds_crit or {"fixed": np.full(n, 26.0), "free_oscillatory": np.array([1.5, np.nan, 1.6, np.nan])}
    return SimpleNamespace(
        survey={"model": "yeh_chen_1990"}, points={"speed": speeds, "eigenvalues": {"free": lam}},
        designs={"eps": eps.ravel(), "t": t.ravel(), "critical_speed": crit,
                 "strategy_case": np.full(n, case if case is not None else 0, np.int8)},
    )  # fmt: skip


def test_a_uniform_strategy_map_is_one_sentence_and_angles_are_in_degrees():
    from jaxmoto.outputs.survey_figures import plot_strategy_map
    from jaxmoto.yeh_chen.closed_forms import STRATEGY_CODES

    a = next(k for k, v in STRATEGY_CODES.items() if v == "A")
    ax = plot_strategy_map(_fake_result(case=a), "eps", "t").axes[0]
    assert [t.get_text() for t in ax.texts] == ["every design is case A\n(4 designs)"] and not ax.collections
    assert ax.get_xlabel() == "eps (deg)" and ax.get_xlim()[0] > 20.0  # 0.4 rad = 22.9 deg


def test_critical_speed_maps_explain_the_grey_and_draw_no_colour_bar_for_a_uniform_field():
    from jaxmoto.outputs.survey_figures import plot_critical_speed_maps

    fig = plot_critical_speed_maps(_fake_result(), "eps", "t")
    assert len(fig.axes) == 3  # two panels and one colour bar, the varying one's
    assert "26 m/s everywhere" in fig.axes[0].get_title()
    assert [t.get_text() for lg in fig.legends for t in lg.get_texts()] == [
        "none in the speed range, or an invalid design"
    ]


def test_survey_real_parts_are_one_colour_with_im_on_its_own_axis_and_labels_inside_the_figure():
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from jaxmoto.outputs.survey_figures import plot_survey_real_parts

    fig = plot_survey_real_parts(_fake_result(), design=0)
    ax, im_ax = fig.axes
    assert len({ln.get_color() for ln in ax.get_lines() if np.size(ln.get_xdata()) > 2}) == 1
    assert "|Im" in im_ax.get_ylabel() and "|Im" not in ax.get_ylabel()
    renderer = FigureCanvasAgg(fig).get_renderer()
    fig.draw(renderer)
    box = fig.bbox
    for text in ax.texts:  # the critical-speed labels above the axes (1.5 m/s sits at the left edge)
        b = text.get_window_extent(renderer)
        assert b.x0 >= box.x0 and b.x1 <= box.x1, text.get_text()


def test_fig_8_is_refined_where_real_roots_meet_so_branches_join(figures):
    # Two real roll roots meet near 26.97 m/s and go on as the roll-yaw pair: on the plain 0.05 m/s
    # grid the red branch ended a step before the blue one began.
    xs = np.unique(np.concatenate([np.asarray(ln.get_xdata(), float) for ln in figures["fig08_fixed_real_parts"]
                                   .axes[0].get_lines()]))  # fmt: skip
    near = xs[(xs > 26.9) & (xs < 27.05)]
    assert near.size > 20 and np.diff(near).min() < 0.002
