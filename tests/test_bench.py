"""Benchmark smoke test (agreement, not speed) and the GPU-readiness of the survey kernel."""

import json
import subprocess
import sys

import jax
import jax.numpy as jnp
import pytest

from benchmarks.bench import bench_spec
from jaxmoto.survey.kernel import _chunk_jit, _opts
from jaxmoto.survey.sampling import design_values


@pytest.mark.slow  # the whole benchmark command at its CI size: 12 minutes of the 48 of a loaded full run
def test_bench_smoke_agrees_with_the_numpy_lapack_baseline_and_times_a_whole_survey():
    # CI size: 100 designs x 200 speeds, and the small end-to-end survey timed once; the command
    # exits 1 on any disagreement.
    out = subprocess.run([sys.executable, "-m", "jaxmoto", "bench", "--points", "20000", "--workers", "1",
                          "--shapes", "small", "--repeats", "1", "--no-exported-kernel", "--json"],
                         capture_output=True, text=True)  # fmt: skip
    assert out.returncode == 0, out.stdout + out.stderr
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["points"] == 20000
    # the record says where it was measured, so that two runs can be compared
    assert {"cpu", "cores", "python", "jax", "numpy", "h5py", "jaxmoto", "backend"} <= set(res["machine"])
    small = res["end_to_end"]["shapes"]["small"]
    assert small["points"] == 65536 and small["cli_s"]["runs"] == 1
    assert small["cli_s"]["median"] > 0 and small["numpy_s"]["median"] > 0
    assert small["target"] == "vs_bare_startup <= 2" and isinstance(small["target_met"], bool)
    # not timed here: the opt-in exported kernel is what XLA crashed on in a long test session
    assert "cli_exported_kernel_s" not in small
    assert "end to end" in out.stdout and "target" in out.stdout
    for mode in ("classes", "eigenvalues"):
        assert res[mode]["class_disagreements"] == {"fixed": 0, "free": 0}
        assert res[mode]["numpy_points_per_s"] > 0 and res[mode]["jaxmoto_best_points_per_s"] > 0
    # Eigenvalues from the host-side LAPACK call on jaxmoto's state matrices vs NumPy's own
    # assembly: both are backward stable, so they agree to a few eps * ||A||.
    assert res["eigenvalues"]["eigenvalue_max_normwise_rel_diff"] < 1e-10
    assert res["classes"]["flops_per_point"] > 0


def test_survey_kernel_contains_no_lapack_or_cusolver_calls():
    # The classification route must not depend on eig/geev (cuSOLVER on a GPU, and the LAPACK
    # custom calls that hung XLA's CPU runtime): the compiled kernel has no custom calls at all.
    spec = bench_spec(2000, eigenvalues=True)
    values = {n: jnp.asarray(v) for n, v in design_values(spec, 0, spec.chunk).items()}
    base = jax.tree_util.tree_map(jnp.float64, spec.base_params())
    text = _chunk_jit.lower(values, base, jnp.asarray(spec.speed_grid()), model=spec.model_info,
                            consistent_fields=tuple(spec.consistent), opts=_opts(spec)).as_text()  # fmt: skip
    assert "custom_call" not in text
    assert "lapack" not in text.lower() and "cusolver" not in text.lower()


def test_bench_rejects_an_unknown_end_to_end_shape_before_timing_anything():
    out = subprocess.run([sys.executable, "-m", "jaxmoto", "bench", "--shapes", "small,huge"],
                         capture_output=True, text=True, timeout=120)  # fmt: skip
    assert out.returncode == 2
    assert "unknown end-to-end shape(s) huge: choose from small, eigen, big or none" in out.stderr
    assert "NumPy baseline" not in out.stdout


def test_the_bench_commands_functions_pickle_for_its_worker_processes():
    # ``python -m jaxmoto bench`` with its default workers crashed when the benchmark was run as
    # a file (runpy): a pool worker could not unpickle the functions it was sent.  The command now
    # runs ``python -m benchmarks.bench`` (a module of the source tree), whose functions pickle.
    import pickle

    import benchmarks.bench as bench

    assert pickle.loads(pickle.dumps(bench._noop)) is bench._noop
