"""Survey (d): the Whipple bicycle benchmark (Meijaard et al. 2007) speed sweep.

One design, 1000 speeds from 0 to 10 m/s (the engine needs a positive speed: 0.01 m/s), with
eigenvalues stored: Fig. 3 of the benchmark paper, and the weave (4.29238253634111 m/s) and
capsize (6.02426201538837 m/s) speeds found by the survey engine.
"""

from common import run_script

from jaxmoto.outputs.survey_figures import plot_survey_real_parts
from jaxmoto.survey.spec import SurveySpec


def make_spec(quick: bool) -> SurveySpec:
    return SurveySpec.from_dict({
        "name": "whipple_benchmark",
        "model": "whipple_meijaard_2007",
        "speeds": {"start": 0.01, "stop": 10.0, "count": 100 if quick else 1000, "bracket_step": 0.05},
        "store": {"eigenvalues": True},
        "chunk": 1,
    })  # fmt: skip


def figures(result):
    return {"eigenvalues": plot_survey_real_parts(result, ylim=(-10.0, 10.0),
                                                  title="Whipple benchmark: eigenvalues vs speed")}  # fmt: skip


if __name__ == "__main__":
    run_script(make_spec, figures, description=__doc__)
