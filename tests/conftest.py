"""Test configuration: float64 and strict dtype promotion for the tests, not the library; the XLA
compilation cache; which files share a worker process (their compiled kernels); the tiers.

Survey definitions that several files run are fixtures here, each the one owner of its kernel's
inputs (``grid_survey``, ``sobol_survey``, ``chunk4_survey``, ``stream_survey``, ``whipple_survey``,
``cli_spec_toml``): no test module imports another.  Helpers shared by several files live beside this one and are
imported by name (``tests/`` is on ``sys.path``): ``toy_models`` (closed-form test models),
``numpy_whipple`` (the independent NumPy eigenvalues + brentq route to the Whipple bicycle's
speeds), ``survey_files`` (a survey file's datasets, compared), ``symbolic_motorcycle`` (sympy).
"""

import copy
import os

import jax
import pytest

jax.config.update("jax_enable_x64", True)

# -- one compilation cache for the session ----------------------------------------------------
# The suite's time is XLA compilation, and every process compiles for itself: the xdist workers
# and the CLI runs and worker pools the tests start.  They all share one persistent cache, so a
# program compiled in one is loaded by the others (and jaxmoto keeps its programs beside it,
# jaxmoto.core.programs).  The cache is fresh for each session (one that outlived a run would hide
# compile-time regressions): a folder in the controller's basetemp, the parent of the workers'
# own, which pytest prunes as it prunes the others.  Every compile is written (threshold 0, not
# jaxmoto's CACHE_MIN_COMPILE_SECONDS): small programs recur across files as often as kernels.
# JAXMOTO_TEST_CACHE_WRITES=0 makes the pytest processes read it only, as before issue 23.7: XLA's
# executable serialisation once aborted a single long test process (SIGABRT in
# compilation_cache.put_executable_and_time, jax 0.10.2, after some 500 tests' compilations);
# xdist's four workers keep each process short.
CACHE_MIN_COMPILE = 0.0 if os.environ.get("JAXMOTO_TEST_CACHE_WRITES", "1") != "0" else 1e9


@pytest.hookimpl(trylast=True)  # after the tmp_path plugin has set up basetemp
def pytest_configure(config):
    if not hasattr(config, "workerinput"):  # the controller (or a run without xdist)
        os.environ["JAXMOTO_CACHE_DIR"] = str(config._tmp_path_factory.getbasetemp() / "xla-cache")
    # workers and the subprocesses of tests inherit the controller's environment
    jax.config.update("jax_compilation_cache_dir", os.environ["JAXMOTO_CACHE_DIR"])
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE)


@pytest.fixture(autouse=True)
def _session_cache_threshold(monkeypatch):
    """In-process entry points (``cli.main``, ``configure_jax`` at a test module's import) set
    the threshold to jaxmoto's own (``CACHE_MIN_COMPILE_SECONDS``): keep the session's."""
    import jaxmoto._checks

    monkeypatch.setattr(jaxmoto._checks, "CACHE_MIN_COMPILE_SECONDS", CACHE_MIN_COMPILE)
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE)


# Strict promotion makes an accidental float32 (or weak-type) mix an error in the tests.
jax.config.update("jax_numpy_dtype_promotion", "strict")


def _random_yeh_chen_designs(n, seed, *, base=None, names=None, spread=0.2, damper=None):
    """``n`` valid Yeh & Chen designs (H, j, Z1 made consistent): the parameters ``names`` (default
    every one but g and B) of ``base`` (default Table 1) each scaled by a factor drawn uniformly in
    [1 - spread, 1 + spread], and the steering damper B drawn in ``damper`` (a range, N m s/rad) if
    given.  Invalid draws are redrawn, so the designs are physical by construction."""
    import numpy as np

    import jaxmoto

    base = jaxmoto.weir_125cc() if base is None else base
    names = [k for k in base.to_dict() if k not in ("g", "B")] if names is None else list(names)
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        d = {k: getattr(base, k) * rng.uniform(1 - spread, 1 + spread) for k in names}
        if damper is not None:
            d["B"] = rng.uniform(*damper)
        p = jaxmoto.yeh_chen.consistent(base.replace(**d))
        if int(jaxmoto.validity(p)) == 0:
            out.append(p)
    return out


@pytest.fixture(scope="session")
def random_designs():
    """Factory of random valid Yeh & Chen designs: ``random_designs(n, seed, base=, names=, spread=, damper=)``."""
    return _random_yeh_chen_designs


# -- survey definitions that several files run ------------------------------------------------
# Each is a factory, ``fixture(**changes) -> dict`` (a fresh copy; a change replaces a top-level
# key), for ``SurveySpec.from_dict``.  Files that run one keep its kernel inputs (model, varied
# parameters' names, chunk, speed count, stored outputs) and change only values or sampling, so
# the kernel is compiled once for all of them (KERNEL_GROUPS, below).
def _factory(base):
    return lambda **changes: {**copy.deepcopy(base), **changes}


_GRID_SURVEY = {
    "name": "small_grid",
    "model": "yeh_chen_1990",
    "consistent": ["H", "j", "Z1"],
    "chunk": 4,
    "overrides": {"B": 0.8},
    "speeds": {"start": 1.0, "stop": 40.0, "count": 14},
    "sampling": {"method": "grid"},
    # Ixz = -20 kg m^2 is inside its own domain (any sign) but with Ix Iz = 304 kg^2 m^4 < Ixz^2 the
    # rear-frame inertia tensor is not positive definite: a design invalid only in combination.
    "parameters": {
        "t": {"min": 0.05, "max": 0.11, "count": 3},
        "m1": {"values": [18.0, 26.0]},
        "Ixz": {"values": [-20.0, -6.92]},
    },
    "store": {"eigenvalues": True, "gains": True},
}


@pytest.fixture(scope="session")
def grid_survey():
    """Yeh & Chen grid survey: t (3) x m1 (2) x Ixz (2; -20 kg m^2 invalid in combination), B = 0.8
    N m s/rad, chunk 4 (3 chunks), 14 speeds over 1-40 m/s, eigenvalues and gains stored."""
    return _factory(_GRID_SURVEY)


_SOBOL_SURVEY = {
    "name": "crash",
    "model": "yeh_chen_1990",
    "consistent": ["H", "j", "Z1"],
    "chunk": 3,
    "speeds": {"start": 2.0, "stop": 30.0, "count": 8, "bracket_step": 0.5},
    "sampling": {"method": "sobol", "count": 30, "seed": 5},
    "parameters": {"t": {"min": 0.05, "max": 0.11}, "eps": {"min": 0.35, "max": 0.6}},
    "store": {"eigenvalues": True, "gains": True},
}


@pytest.fixture(scope="session")
def sobol_survey():
    """Yeh & Chen Sobol survey: 30 designs over t and eps (seed 5), chunk 3 (10 chunks, the
    crash tests' many small writes), 8 speeds over 2-30 m/s, eigenvalues and gains stored."""
    return _factory(_SOBOL_SURVEY)


_CHUNK4_SURVEY = {
    "name": "write",
    "model": "yeh_chen_1990",
    "consistent": ["H", "j", "Z1"],
    "chunk": 4,
    "speeds": {"start": 2.0, "stop": 30.0, "count": 16, "bracket_step": 0.5},
    "sampling": {"method": "sobol", "count": 30, "seed": 5},  # 8 chunks, the last one short
    "parameters": {"t": {"min": 0.05, "max": 0.11}, "eps": {"min": 0.35, "max": 0.6}},
    "store": {"eigenvalues": True},
}


@pytest.fixture(scope="session")
def chunk4_survey():
    """Yeh & Chen Sobol survey over t and eps in chunks of 4 (30 designs: 8 chunks, the last one
    short), 16 speeds over 2-30 m/s, eigenvalues stored: test_disk_full's kernel (its TOML grid)."""
    return _factory(_CHUNK4_SURVEY)


_STREAM_SURVEY = {
    "name": "stream_grid",
    "model": "yeh_chen_1990",
    "consistent": ["H", "j", "Z1"],
    "chunk": 4,
    "overrides": {"B": 1.5},
    "speeds": {"start": 1.0, "stop": 40.0, "count": 12},
    "parameters": {"eps": {"min": 0.35, "max": 0.60, "count": 4}, "t": {"min": 0.04, "max": 0.12, "count": 4}},
    "store": {"eigenvalues": True},
}


@pytest.fixture(scope="session")
def stream_survey():
    """Yeh & Chen grid survey: eps (4) x t (4), B = 1.5 N m s/rad, chunk 4 (4 chunks), 12 speeds
    over 1-40 m/s, eigenvalues stored (test_stream's, with its rerun settings added)."""
    return _factory(_STREAM_SURVEY)


_WHIPPLE_SURVEY = {
    "name": "whipple",
    "model": "whipple_meijaard_2007",
    "speeds": {"start": 0.5, "stop": 10.0, "count": 96},
    "store": {"eigenvalues": True},
}


@pytest.fixture(scope="session")
def whipple_survey():
    """The Whipple bicycle's benchmark design (Meijaard et al. 2007) alone, 96 speeds over
    0.5-10 m/s, eigenvalues stored: the survey kernel of a model other than Yeh & Chen's."""
    return _factory(_WHIPPLE_SURVEY)


@pytest.fixture(scope="session")
def cli_spec_toml():
    """The CLI tests' survey as TOML: a grid of t (4) x Ixz (3; -20 kg m^2 invalid in combination),
    chunk 3 (4 chunks), 12 speeds over 2-30 m/s, max_real stored."""
    return """
name = "cli"
model = "yeh_chen_1990"
consistent = ["H", "j", "Z1"]
chunk = 3
[speeds]
start = 2.0
stop = 30.0
count = 12
bracket_step = 0.5
[sampling]
method = "grid"
[parameters]
t = { min = 0.05, max = 0.11, count = 4 }
# Ixz = -20 kg m^2 makes the rear-frame inertia tensor indefinite (Ix Iz = 304 < 400): invalid
# only in combination, so the spec is accepted and the designs are counted by reason.
Ixz = { values = [-20.0, -6.92, -3.0] }
[store]
max_real = true
"""


# -- which worker runs which file -------------------------------------------------------------
# The suite's time is XLA compilation (a survey kernel takes ~20 s per distinct shape: model,
# varied parameters, chunk, speed count, bracket grid, stored outputs), and a compiled program is
# shared only inside one process (the pytest process never writes the persistent cache, above).
# Files whose surveys use the same kernel shape therefore run in the same worker: pyproject's
# ``--dist loadgroup`` keeps an ``xdist_group`` together, and every other file is its own group
# (what ``--dist loadfile`` did).  Each entry says what the files share.
KERNEL_GROUPS = {
    # grid_survey: t, m1, Ixz; chunk 4; 14 speeds; eigenvalues and gains.
    "yeh_chen_grid": ("test_survey.py", "test_distributed.py"),
    # stream_survey: eps, t; chunk 4; 12 speeds over 1-40 m/s; eigenvalues.
    "stream_grid": ("test_stream.py", "test_tally.py", "test_plots.py", "test_viewer.py"),
    # sobol_survey: t, eps; chunk 3; 8 speeds over 2-30 m/s; eigenvalues and gains.
    "crash_sobol": ("test_store.py", "test_netcdf.py"),
    # chunk4_survey: t, eps; chunk 4; 16 speeds over 2-30 m/s; eigenvalues (or max_real, which
    # computes them the same way).
    "disk_full": ("test_disk_full.py", "test_exported.py", "test_write_path.py"),
    # cli_spec_toml: t, Ixz; chunk 3; 12 speeds; max_real.
    "cli_grid": ("test_cli.py", "test_cli_messages.py", "test_interrupt.py"),
}
_GROUP_OF = {f: g for g, files in KERNEL_GROUPS.items() for f in files}
# The groups that took longest (a --durations run, 2026-12-21), started first: a worker handed one
# of them last would run on alone after the others have finished.  Every other group follows in
# collection order.
LONGEST_FIRST = ("stream_grid", "yeh_chen_grid", "disk_full", "crash_sobol", "test_main_job.py",
                 "test_boundaries.py", "test_stored_gradients.py", "test_stability.py", "test_sensitivity.py",
                 "cli_grid", "test_roots.py")  # fmt: skip


def _group(item):
    return _GROUP_OF.get(item.path.name, item.path.name)


@pytest.hookimpl(tryfirst=True)
def pytest_collection_modifyitems(config, items):
    if not config.pluginmanager.hasplugin("xdist"):
        return
    for item in items:
        if item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(_group(item)))
    rank = {g: i for i, g in enumerate(LONGEST_FIRST)}
    items.sort(key=lambda item: rank.get(_group(item), len(rank)))  # stable: files keep their order
