"""The chunk kernel kept across processes (jaxmoto.survey.exported): the same numbers as tracing
it afresh, one file per program, and a damaged file is replaced rather than trusted."""

from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxmoto.survey import exported, kernel
from jaxmoto.survey.kernel import _opts
from jaxmoto.survey.sampling import design_values
from jaxmoto.survey.spec import SurveySpec


@pytest.fixture(scope="module")
def spec_dict(chunk4_survey):
    """The chunk-of-4 survey (conftest) with max_real stored, which computes the eigenvalues as
    storing them does: the traced kernel is then the one the session has compiled already."""
    return chunk4_survey(name="exported", sampling={"method": "sobol", "count": 8, "seed": 5}, store={"max_real": True})


def _args(spec):
    model = spec.model_info
    varied = {k: jnp.asarray(v) for k, v in design_values(spec, 0, spec.chunk).items()}
    base = {k: jnp.float64(v) for k, v in model.as_dict(spec.base_params()).items()}
    kw = {"model": model, "consistent_fields": tuple(spec.consistent), "opts": _opts(spec)}
    return (varied, base, jnp.asarray(spec.speed_grid())), kw


# Slow tier: the exported module is compiled again after each deserialisation (minutes for this
# kernel); the fast tier keeps the cache key and the switch (below), which compile nothing.
@pytest.mark.slow
def test_the_exported_kernel_gives_the_traced_kernels_numbers_and_is_reused(spec_dict, tmp_path, monkeypatch):
    monkeypatch.setattr(exported, "_folder", lambda: tmp_path)
    spec = SurveySpec.from_dict(spec_dict)
    args, kw = _args(spec)
    traced = kernel._dict_kernel_jit(*args, **kw)
    first = exported.call_exported(kernel._dict_kernel_jit, *args, **kw)  # exports and writes the file
    files = list(tmp_path.glob("chunk-*.jaxexport"))
    assert len(files) == 1
    exported._load.cache_clear()
    again = exported.call_exported(kernel._dict_kernel_jit, *args, **kw)  # reads it back
    assert list(tmp_path.glob("chunk-*.jaxexport")) == files
    for got in (first, again):
        leaves_t, tree_t = jax.tree_util.tree_flatten(traced)
        leaves_g, tree_g = jax.tree_util.tree_flatten(got)
        assert tree_t == tree_g
        for a, b in zip(leaves_t, leaves_g, strict=True):
            assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True)


@pytest.mark.slow  # every exported call compiles the deserialised module again (minutes)
def test_a_damaged_file_is_traced_again_and_replaced(spec_dict, tmp_path, monkeypatch):
    monkeypatch.setattr(exported, "_folder", lambda: tmp_path)
    spec = SurveySpec.from_dict(spec_dict)
    args, kw = _args(spec)
    exported.call_exported(kernel._dict_kernel_jit, *args, **kw)
    (path,) = tmp_path.glob("chunk-*.jaxexport")
    good = path.read_bytes()
    path.write_bytes(b"not a module")
    exported._load.cache_clear()
    out = exported.call_exported(kernel._dict_kernel_jit, *args, **kw)
    assert path.read_bytes() == good
    assert np.array_equal(np.asarray(out[1]["valid"]), np.asarray(kernel._dict_kernel_jit(*args, **kw)[1]["valid"]))


@pytest.mark.slow  # a 17-speed kernel of its own, traced, exported and compiled
def test_another_shape_gets_its_own_file(spec_dict, tmp_path, monkeypatch):
    monkeypatch.setattr(exported, "_folder", lambda: tmp_path)
    for count in (16, 17):
        spec = SurveySpec.from_dict({**spec_dict, "speeds": {**spec_dict["speeds"], "count": count}})
        exported.call_exported(kernel._dict_kernel_jit, *_args(spec)[0], **_args(spec)[1])
    assert len(list(tmp_path.glob("chunk-*.jaxexport"))) == 2


def test_the_key_changes_with_the_package_source_and_the_models_modules(spec_dict, monkeypatch):
    spec = SurveySpec.from_dict(spec_dict)
    args, kw = _args(spec)
    key = exported._key(args, kw["model"], kw["consistent_fields"], kw["opts"])
    monkeypatch.setattr(exported, "package_source_hash", lambda: "an edited checkout")
    assert exported._key(args, kw["model"], kw["consistent_fields"], kw["opts"]) != key
    monkeypatch.undo()
    # Yeh & Chen's extension points live in modules other than its descriptor's: all are hashed.
    model = kw["model"]
    modules = {f.__module__ for f in model.callables()}
    assert {"jaxmoto.yeh_chen.equations", "jaxmoto.yeh_chen.model", "jaxmoto.yeh_chen.steady"} <= modules


def test_the_exported_kernel_is_off_unless_switched_on_and_needs_a_cache(monkeypatch):
    cache = jax.config.jax_compilation_cache_dir  # the test session's (conftest)
    assert cache
    monkeypatch.delenv(exported.ENV, raising=False)
    assert exported._folder() is None
    monkeypatch.setenv(exported.ENV, "0")
    assert exported._folder() is None
    monkeypatch.setenv(exported.ENV, "1")
    assert exported._folder() == Path(cache) / "jaxmoto-exported"
