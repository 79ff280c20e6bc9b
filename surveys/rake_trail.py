"""Survey (b): rake x trail stability map of the Table 1 motorcycle, fixed and free control.

100 x 100 designs (rake 0.25-0.70 rad, trail 0.02-0.14 m, c1 kept consistent with the steering
geometry) at 100 speeds: 1,000,000 points.  Figures: class maps at a few speeds, maps of U_c,
U_c', U_c'' and of the strategy case.
"""

from pathlib import Path

from common import run_script

from jaxmoto.outputs.survey_figures import plot_critical_speed_maps, plot_stability_maps, plot_strategy_map
from jaxmoto.survey.spec import SurveySpec

SPEC = Path(__file__).with_suffix(".toml")


def make_spec(quick: bool) -> SurveySpec:
    spec = SurveySpec.from_toml(SPEC)
    if quick:
        axes = tuple(a.__class__(a.name, a.min, a.max, 12, None) for a in spec.parameters)
        spec = spec.replace(parameters=axes, speeds=spec.speeds.__class__(1.0, 40.0, 20, 0.1), chunk=48,
                            rerun=spec.rerun.__class__(("eps", "t"), (0,)))  # fmt: skip
    return spec


def figures(result):
    return {
        "stability_maps": plot_stability_maps(result, "eps", "t", speeds=(5.0, 7.0, 15.0, 30.0),
                                              title="Stability over rake and trail"),
        "critical_speed_maps": plot_critical_speed_maps(result, "eps", "t"),
        "strategy_map": plot_strategy_map(result, "eps", "t"),
    }  # fmt: skip


if __name__ == "__main__":
    run_script(make_spec, figures, description=__doc__)
