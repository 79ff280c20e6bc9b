"""Compiled programs kept across processes (jaxmoto.core.programs) and the single-point API's
arrays of speeds: the same numbers as tracing afresh, files written only from a fresh compile."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import jaxmoto
from jaxmoto.core import analysis, programs
from jaxmoto.whipple import WHIPPLE, meijaard_2007
from jaxmoto.yeh_chen import YEH_CHEN


def _program(x, y, model, scale):
    del model
    return {"a": jnp.sin(x) * scale + y, "b": jnp.cumsum(x) ** 2}


_program_jit = jax.jit(_program, static_argnames=("model", "scale"))


@pytest.fixture
def kept(tmp_path, monkeypatch):
    """Programs kept in tmp_path, written whatever the compile time.  XLA's own cache writes
    nothing meanwhile: the test's reference call (plain jit) would otherwise leave an entry that
    call_compiled then hits, and a program from a cache hit is never kept (as designed)."""
    monkeypatch.setattr(programs, "folder", lambda: tmp_path)
    monkeypatch.setattr(programs, "_min_compile_seconds", lambda: 0.0)
    monkeypatch.setattr(programs, "_loaded", {})
    before = jax.config.jax_persistent_cache_min_compile_time_secs
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 1e9)
    yield tmp_path
    jax.config.update("jax_persistent_cache_min_compile_time_secs", before)


def test_a_kept_program_gives_the_traced_numbers_and_is_read_back(kept):
    x, y = np.linspace(0.1, 2.0, 7), np.float64(0.5)
    scale = 1.0 + np.pi * 1e-3  # a program no other test compiles: a fresh compile, so it is written
    want = _program_jit(x, y, model=WHIPPLE, scale=scale)
    first = programs.call_compiled("t", _program_jit, (x, y), {"model": WHIPPLE, "scale": scale}, model=WHIPPLE)
    files = list(kept.glob("t-*.jaxexec"))
    assert len(files) == 1
    programs._loaded.clear()  # as a fresh process: loaded from the file, not traced
    again = programs.call_compiled("t", _program_jit, (x, y), {"model": WHIPPLE, "scale": scale}, model=WHIPPLE)
    for got in (first, again):
        assert set(got) == {"a", "b"}
        for k in got:
            assert np.array_equal(np.asarray(got[k]), np.asarray(want[k]))
    assert list(kept.glob("t-*.jaxexec")) == files


def test_a_damaged_file_is_compiled_again_and_replaced(kept):
    x, y, static = np.linspace(0.1, 2.0, 5), np.float64(0.25), {"model": WHIPPLE, "scale": 1.0 + np.e * 1e-3}
    programs.call_compiled("t", _program_jit, (x, y), static, model=WHIPPLE)
    (path,) = kept.glob("t-*.jaxexec")
    path.write_bytes(b"not an executable")
    programs._loaded.clear()
    out = programs.call_compiled("t", _program_jit, (x, y), static, model=WHIPPLE)
    assert np.array_equal(np.asarray(out["a"]), np.asarray(_program_jit(x, y, **static)["a"]))
    # Compiled again in this process: a hit in JAX's in-memory caches is no persistent-cache hit.
    assert path.read_bytes() != b"not an executable"


def test_nothing_is_written_from_a_compilation_cache_hit(kept):
    """A deserialised executable serialised again lacks kernels (module docstring): never written."""
    x, y, static = np.linspace(0.1, 2.0, 3), np.float64(1.5), {"model": WHIPPLE, "scale": 2.0}

    def hit(*args, **kwargs):
        programs._count_hit("/jax/compilation_cache/cache_hits")
        return compile_(*args, **kwargs)

    compile_ = jax.stages.Lowered.compile
    with pytest.MonkeyPatch.context() as m:
        m.setattr(jax.stages.Lowered, "compile", hit)
        out = programs.call_compiled("t", _program_jit, (x, y), static, model=WHIPPLE)
    assert not list(kept.glob("t-*"))
    assert np.array_equal(np.asarray(out["b"]), np.asarray(_program_jit(x, y, **static)["b"]))


def test_the_key_follows_shapes_statics_and_the_package_source(monkeypatch):
    x, y = np.linspace(0.1, 2.0, 3), np.float64(1.5)
    k = programs.key("t", (x, y), {"model": WHIPPLE, "scale": 2.0}, WHIPPLE)
    assert programs.key("t", (x[:2], y), {"model": WHIPPLE, "scale": 2.0}, WHIPPLE) != k
    assert programs.key("t", (x, y), {"model": WHIPPLE, "scale": 3.0}, WHIPPLE) != k
    assert programs.key("t", (x, y), {"model": YEH_CHEN, "scale": 2.0}, YEH_CHEN) != k
    monkeypatch.setattr(programs, "package_source_hash", lambda: "an edited checkout")
    assert programs.key("t", (x, y), {"model": WHIPPLE, "scale": 2.0}, WHIPPLE) != k


def test_off_without_a_cache_or_when_switched_off(monkeypatch):
    assert programs.folder() is not None  # the session's cache (conftest)
    monkeypatch.setenv(programs.ENV, "0")
    assert programs.folder() is None


@pytest.mark.parametrize("model, p, control", [(WHIPPLE, meijaard_2007(), "free"),
                                               (YEH_CHEN, jaxmoto.weir_125cc(), "free"),
                                               (YEH_CHEN, jaxmoto.weir_125cc(), "fixed")])  # fmt: skip
def test_eigenvalues_of_an_array_of_speeds_are_lapacks_of_each_state_matrix(model, p, control):
    speeds = np.array([0.5, 1.0, 3.7, 4.29, 6.0, 9.5, 20.0])
    got = np.asarray(analysis.eigenvalues(model, p, speeds, control))
    assert got.shape == (len(speeds), len(model.states[control]))
    for s, U in enumerate(speeds):
        A = np.asarray(analysis.state_matrix(model, p, U, control))
        ref = np.linalg.eigvals(A)  # NumPy's LAPACK, the independent reference
        scale = np.max(np.abs(ref))
        # Same multiset: each computed eigenvalue has a reference one within 1e-12 of the spectral radius.
        assert np.all(np.min(np.abs(got[s][:, None] - ref[None, :]), axis=1) <= 1e-12 * scale)
        assert np.all(np.diff(got[s].real) <= 0)  # sorted by decreasing real part
        assert np.array_equal(got[s], np.asarray(analysis.eigenvalues(model, p, U, control)))


def test_model_apis_take_arrays_of_speeds_too():
    speeds = np.array([1.0, 4.0, 8.0])
    w = np.asarray(jaxmoto.whipple.eigenvalues(meijaard_2007(), speeds))  # its own matrices: rounding apart
    got = np.asarray(analysis.eigenvalues(WHIPPLE, meijaard_2007(), speeds))
    assert np.max(np.abs(w - got)) <= 1e-12 * np.max(np.abs(w))
    y = np.asarray(jaxmoto.eigenvalues(jaxmoto.weir_125cc(), speeds, "free"))
    ref = np.asarray(analysis.eigenvalues(YEH_CHEN, jaxmoto.weir_125cc(), speeds, "free"))
    assert np.max(np.abs(y - ref)) <= 1e-12 * np.max(np.abs(ref))


def test_an_array_of_speeds_is_checked_like_one_speed():
    with pytest.raises(ValueError, match="forward speed"):
        analysis.eigenvalues(YEH_CHEN, jaxmoto.weir_125cc(), np.array([1.0, -2.0]), "free")
    with pytest.raises(ValueError, match="one speed expected"):
        analysis.state_matrix(YEH_CHEN, jaxmoto.weir_125cc(), np.array([1.0, 2.0]), "free")
    with pytest.raises(ValueError, match="1-D"):
        analysis.eigenvalues(YEH_CHEN, jaxmoto.weir_125cc(), np.ones((2, 2)), "free")
