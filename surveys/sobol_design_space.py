"""Survey (c): Sobol survey of 10 parameters, 8192 designs x 128 speeds (1,048,576 points).

Figures: class fractions vs speed for both controls, the distributions of U_c, U_c', U_c'', and
the strategy-case map over trail and rake.
"""

from pathlib import Path

from common import run_script

from jaxmoto.outputs.survey_figures import plot_critical_speed_histograms, plot_stable_fraction, plot_strategy_map
from jaxmoto.survey.spec import Sampling, SurveySpec

SPEC = Path(__file__).with_suffix(".toml")


def make_spec(quick: bool) -> SurveySpec:
    spec = SurveySpec.from_toml(SPEC)
    if quick:
        spec = spec.replace(sampling=Sampling("sobol", 256, 1990), chunk=64)
    return spec


def figures(result):
    return {
        "stable_fraction": plot_stable_fraction(result),
        "critical_speed_histograms": plot_critical_speed_histograms(result),
        "strategy_map": plot_strategy_map(result, "eps", "t", title="Strategy case over rake and trail"),
    }


if __name__ == "__main__":
    run_script(make_spec, figures, description=__doc__)
