"""Survey (a): the paper's design (Table 1) at fine speed resolution, both controls.

One design, 2000 speeds from 0.5 to 60 m/s with the eigenvalues and steady-state gains stored:
the survey-engine version of Figs 8 and 10, checked against the single-point API by the tests.
"""

from common import run_script

from jaxmoto.outputs.survey_figures import plot_survey_real_parts
from jaxmoto.survey.spec import SurveySpec


def make_spec(quick: bool) -> SurveySpec:
    return SurveySpec.from_dict({
        "name": "paper_design",
        "model": "yeh_chen_1990",
        "speeds": {"start": 0.5, "stop": 60.0, "count": 120 if quick else 2000, "bracket_step": 0.05},
        "store": {"eigenvalues": True, "gains": True},
        "chunk": 1,
    })  # fmt: skip


def figures(result):
    return {
        "real_parts": plot_survey_real_parts(result, ylim=(-20.0, 10.0),
                                             title="Table 1: eigenvalues vs speed (fixed above, free below)"),
    }  # fmt: skip


if __name__ == "__main__":
    run_script(make_spec, figures, description=__doc__)
