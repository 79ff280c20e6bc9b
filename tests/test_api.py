"""Public API hygiene (after python-control's docstring and kwargs tests)."""

import inspect
import re

import pytest

import jaxmoto
import jaxmoto.analyze_cli
import jaxmoto.core.modes
import jaxmoto.core.response
import jaxmoto.outputs.design_figures
import jaxmoto.outputs.palette
import jaxmoto.outputs.paper_figures
import jaxmoto.outputs.survey_figures
import jaxmoto.outputs.tally
import jaxmoto.survey.analyze
import jaxmoto.survey.design_curves
import jaxmoto.whipple
import jaxmoto.yeh_chen.modes

MODULES = [
    jaxmoto,
    jaxmoto.core.modes,
    jaxmoto.analyze_cli,
    jaxmoto.survey.analyze,
    jaxmoto.survey.design_curves,
    jaxmoto.outputs.design_figures,
    jaxmoto.core.response,
    jaxmoto.whipple,
    jaxmoto.yeh_chen.modes,
    jaxmoto.outputs.palette,
    jaxmoto.outputs.tally,
    jaxmoto.outputs.paper_figures,
    jaxmoto.outputs.survey_figures,
]


def public_functions():
    for mod in MODULES:
        for name in mod.__all__:
            obj = getattr(mod, name)
            if inspect.isfunction(obj):
                yield f"{mod.__name__}.{name}", obj


@pytest.mark.parametrize(("name", "fn"), list(public_functions()))
def test_every_public_argument_is_documented(name, fn):
    doc = inspect.getdoc(fn) or ""
    assert doc, f"{name} has no docstring"
    params = [p for p in inspect.signature(fn).parameters.values() if p.kind not in (p.VAR_POSITIONAL,)]
    for p in params:
        label = "**" + p.name if p.kind == p.VAR_KEYWORD else p.name
        # numpydoc allows several names on one line: "x, y : str".
        pattern = rf"^(?:\w+, )*{re.escape(label)}\b"
        assert re.search(pattern, doc, re.M), f"{name}: argument {label!r} not documented"


def test_all_names_exist():
    for mod in MODULES:
        for name in mod.__all__:
            assert hasattr(mod, name), (mod.__name__, name)


def test_unknown_keywords_are_rejected():
    p = jaxmoto.weir_125cc()
    with pytest.raises(TypeError):
        jaxmoto.critical_speeds(p, steps=0.1)
    with pytest.raises(TypeError):
        jaxmoto.weir_125cc(Rake=0.5)
    with pytest.raises(TypeError):
        jaxmoto.whipple.meijaard_2007(wheelbase=1.0)


def test_run_survey_refuses_an_executor_named_by_a_string_and_the_removed_keywords(tmp_path):
    # Nothing was released, so the pre-executor keywords and module paths were deleted, not kept.
    import importlib

    from jaxmoto.survey.run import run_survey

    spec = jaxmoto.SurveySpec.from_dict({"name": "x", "model": "yeh_chen_1990", "speeds": {"start": 1, "stop": 10,
                                         "count": 3}, "sampling": {"method": "grid"}, "parameters": {}})  # fmt: skip
    with pytest.raises(TypeError, match="executor must be an executor object"):
        run_survey(spec, tmp_path / "x.h5", executor="local", progress=False)
    with pytest.raises(TypeError, match="workers"):
        run_survey(spec, tmp_path / "x.h5", workers=2, progress=False)
    for name in ("jaxmoto.store", "jaxmoto.distributed"):
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(name)
    with pytest.raises(AttributeError):
        jaxmoto.analysis  # noqa: B018 -- the old alias of jaxmoto.core.analysis


def test_a_yeh_chen_name_asked_of_the_package_root_says_where_it_lives():
    with pytest.raises(AttributeError, match=r"'steady_state': it is Yeh & Chen's, jaxmoto\.yeh_chen\.steady_state$"):
        jaxmoto.steady_state  # noqa: B018 -- a top-level name before the model-first API
    with pytest.raises(AttributeError, match=r"has no attribute 'no_such_name'$"):
        jaxmoto.no_such_name  # noqa: B018
