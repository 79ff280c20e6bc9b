"""The schema is the one owner of dataset names: the rows a chunk kernel returns are exactly the
datasets the layout declares (same paths, shapes, dtypes), for each built-in model with every
optional output stored, and a model's categorical outputs come with the model's own code table."""

import numpy as np
import pytest

from jaxmoto.outputs.schema import layout, paths
from jaxmoto.survey.kernel import compute_chunk
from jaxmoto.survey.spec import SurveySpec
from jaxmoto.yeh_chen import StrategyCase
from jaxmoto.yeh_chen.closed_forms import STRATEGY_CODES
from jaxmoto.yeh_chen.model import YEH_CHEN

SPECS = {
    "yeh_chen": {
        "name": "rows",
        "model": "yeh_chen_1990",
        "chunk": 4,
        "speeds": {"start": 2.0, "stop": 30.0, "count": 6},
        "sampling": {"method": "grid"},
        "parameters": {"t": {"values": [0.05, 0.11]}, "eps": {"values": [0.35, 0.6]}},
        "store": {"eigenvalues": True, "gains": True, "gradients": ["critical_speed/fixed"]},
    },
    "whipple": {
        "name": "rows",
        "model": "whipple_meijaard_2007",
        "chunk": 2,
        "speeds": {"start": 1.0, "stop": 10.0, "count": 4},
        "sampling": {"method": "grid"},
        "parameters": {"c": {"values": [0.06, 0.08]}},
        "store": {"max_real": True},
    },
}


# Yeh & Chen with eigenvalues, gains and gradients stored compiles for minutes: the slow tier; the
# fast tier keeps the same check on the Whipple kernel.
@pytest.mark.parametrize("name", [pytest.param("yeh_chen", marks=pytest.mark.slow), "whipple"])
def test_the_rows_of_a_chunk_are_exactly_the_layouts_datasets(name):
    spec = SurveySpec.from_dict(SPECS[name])
    rows, _ = compute_chunk(spec, 0)
    n = min(spec.chunk, spec.n_designs)
    declared = {d.path: d for d in layout(spec, spec.model_info)}
    assert set(rows) == set(declared)
    for path, d in declared.items():
        assert rows[path].shape == (n, *d.shape[1:]), path
        assert rows[path].dtype == np.dtype(d.dtype), path


def test_a_models_categorical_output_is_stored_with_the_models_code_table():
    spec = SurveySpec.from_dict(SPECS["yeh_chen"])
    (case,) = [d for d in layout(spec, YEH_CHEN) if d.path == paths.design_output("strategy_case")]
    assert case.codes == STRATEGY_CODES
    # The table names every StrategyCase, the case letters in upper case (the paper's "A", "B", "C").
    assert case.codes[int(StrategyCase.A)] == "A" and case.codes[int(StrategyCase.BOTH_UNDERSTEER)] == "both_understeer"
    assert case.fill == int(StrategyCase.INVALID)
