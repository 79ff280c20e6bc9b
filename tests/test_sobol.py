"""Global sensitivities: the ``saltelli`` sampling method, :func:`jaxmoto.sobol_indices` (SALib's
estimators on a survey's stored quantity) against the analytic Sobol indices of a model whose
critical speed is a product of two parameters, the NaN policy, and ``python -m jaxmoto sensitivity``."""

import json
import shutil

import h5py
import jax.numpy as jnp
import numpy as np
import pytest
from SALib.analyze import sobol as salib_analyze
from SALib.sample import sobol as salib_sample

import jaxmoto
from jaxmoto.cli import main
from jaxmoto.outputs.hdf5 import SurveyFileLocked, writer_lock
from jaxmoto.outputs.reader import open_survey
from jaxmoto.outputs.sobol import SobolIndices, read_sobol_indices, sobol_indices, store_sobol_indices
from jaxmoto.survey import sampling
from jaxmoto.survey.run import run_survey
from jaxmoto.survey.spec import SpecError, SurveySpec


def descriptor(p, control):
    """x1' = (U - a b) x1, x2' = -c x2: x1 diverges from U = a b on (a real eigenvalue through 0,
    destabilising); c sets a decoupled stable mode and cannot change the critical speed."""
    del control
    M = jnp.eye(2)
    A0 = jnp.array([[-p["a"] * p["b"], 0.0], [0.0, -p["c"]]])
    A1 = jnp.array([[1.0, 0.0], [0.0, 0.0]])
    return M, {0: A0, 1: A1}


PRODUCT = jaxmoto.LinearModel(
    name="product",
    parameters={"a": (1.0, "m/s", "speed scale"), "b": (2.0, "1", "gain"), "c": (1.0, "1/s", "decay rate of x2")},
    states=("x1", "x2"),
    descriptor=descriptor,
    domains=dict.fromkeys("abc", "positive"),
    critical_speeds={"divergence": jaxmoto.CriticalSpeed("default", "divergence", +1, "U = a b")},
)

BOUNDS = {"a": (0.2, 1.8), "b": (1.0, 3.0), "c": (0.5, 2.0)}
N = 1024  # base samples: 1024 (2 * 3 + 2) = 8192 designs
SPEEDS = {"start": 0.1, "stop": 6.0, "count": 8}  # U = a b lies in [0.2, 5.4]: always inside


def spec_dict(**changes):
    d = {"name": "product_sobol", "model": PRODUCT, "chunk": 2048, "speeds": SPEEDS,
         "sampling": {"method": "saltelli", "count": N, "seed": 11},
         "parameters": {k: {"min": lo, "max": hi} for k, (lo, hi) in BOUNDS.items()}}  # fmt: skip
    return d | changes


def analytic_indices():
    """Sobol indices of Y = a b for independent uniform a, b (and c, which Y ignores):
    Var(E[Y|a]) = mu_b^2 var_a, Var(E[Y|b]) = mu_a^2 var_b, and the interaction var_a var_b."""
    (mu_a, var_a), (mu_b, var_b) = (((lo + hi) / 2, (hi - lo) ** 2 / 12) for lo, hi in (BOUNDS["a"], BOUNDS["b"]))
    Va, Vb, Vab = mu_b**2 * var_a, mu_a**2 * var_b, var_a * var_b
    V = Va + Vb + Vab
    return {"a": {"S1": Va / V, "ST": (Va + Vab) / V}, "b": {"S1": Vb / V, "ST": (Vb + Vab) / V},
            "c": {"S1": 0.0, "ST": 0.0}}  # fmt: skip  # a: 0.678, 0.735; b: 0.265, 0.322


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    path = tmp_path_factory.mktemp("sobol") / "product.h5"
    run_survey(SurveySpec.from_dict(spec_dict()), path, progress=False)
    return path


@pytest.fixture
def copy(survey, tmp_path):
    """A copy of the finished survey that a test may change."""
    out = tmp_path / "copy.h5"
    shutil.copyfile(survey, out)
    return out


def test_saltelli_gives_salibs_sample_in_salibs_order_with_n_times_2d_plus_2_designs():
    spec = SurveySpec.from_dict(spec_dict())
    assert spec.n_designs == N * (2 * 3 + 2)
    got = sampling.design_values(spec, 0, spec.n_designs)
    problem = {"num_vars": 3, "names": list(BOUNDS), "bounds": [list(b) for b in BOUNDS.values()]}
    want = salib_sample.sample(problem, N, calc_second_order=True, seed=11)
    for j, k in enumerate(BOUNDS):  # the same operations, u (max - min) + min: equal to the bit
        np.testing.assert_array_equal(got[k], want[:, j])


def test_saltelli_designs_do_not_depend_on_the_chunk_size_or_on_what_was_computed_before():
    values = {}
    for chunk in (64, 256):
        spec = SurveySpec.from_dict(spec_dict(chunk=chunk))
        sampling._saltelli_matrix.cache_clear()  # each chunk as a fresh worker process would compute it
        parts = [sampling.design_values(spec, lo, min(lo + chunk, spec.n_designs))
                 for lo in range(0, spec.n_designs, chunk)][::-1]  # fmt: skip
        values[chunk] = {k: np.concatenate([p[k] for p in parts[::-1]]) for k in BOUNDS}
    for k in BOUNDS:
        np.testing.assert_array_equal(values[64][k], values[256][k])


def test_saltelli_count_must_be_a_power_of_two_and_parameters_ranges():
    with pytest.raises(SpecError, match=r"sampling\.count = 1000: saltelli sampling needs a power of two.*512 or 1024"):
        SurveySpec.from_dict(spec_dict(sampling={"method": "saltelli", "count": 1000}))
    with pytest.raises(SpecError, match=r"parameters\.a\.values: only a grid can list values; saltelli"):
        SurveySpec.from_dict(spec_dict(parameters={"a": {"values": [0.5, 1.0]}}))


def test_sobol_indices_match_the_analytic_indices_of_a_product(survey):
    s = jaxmoto.sobol_indices(survey, "critical_speed/divergence")
    assert isinstance(s, SobolIndices) and list(s) == ["a", "b", "c"] and s.n_base == N
    want = analytic_indices()
    for k in BOUNDS:
        assert set(s[k]) == {"S1", "ST", "S1_conf", "ST_conf"}
        for i in ("S1", "ST"):
            conf = s[k][f"{i}_conf"]
            # conf is SALib's bootstrap half-width at 95 % (1.96 sigma): within 2 conf (about 4
            # sigma) for all six estimates with a correct estimator and correct designs; the
            # half-widths themselves must be small, or the check would say nothing (the S1 of a
            # swapped a and b would be off by 0.41).
            assert conf < 0.1, (k, i, conf)
            assert abs(s[k][i] - want[k][i]) <= max(2 * conf, 0.005), (k, i, s[k][i], want[k][i], conf)
    assert s.by_total() == ["a", "b", "c"]


def test_sobol_indices_reads_a_result_as_the_file_and_stable_widths_as_critical_speeds(survey):
    r = open_survey(survey)
    from_file = sobol_indices(survey, "critical_speed/divergence")
    assert dict(sobol_indices(r, "critical_speed/divergence")) == dict(from_file)
    # The free-running model is stable from the speed grid's start up to U = a b: its widest
    # stable width is a b - start, which has the indices of a b (a shift changes no variance).
    r.designs["stable_width"] = {"default": r.designs["critical_speed"]["divergence"] - SPEEDS["start"]}
    widths = sobol_indices(r, "stable_width/default")
    for k in BOUNDS:
        for i in ("S1", "ST"):
            assert widths[k][i] == pytest.approx(from_file[k][i], abs=1e-9)


def test_nan_values_are_refused_with_counts_dropped_by_block_or_replaced(survey):
    r = open_survey(survey)
    y = r.designs["critical_speed"]["divergence"]
    y[[3, 20]] = np.nan  # base samples 0 and 2 (blocks of 8 designs): "none in the speed range"
    y[40] = np.nan
    r.designs["valid"][40] = 5  # base sample 5: an invalid design
    with pytest.raises(ValueError, match=r"NaN for 3 of 8192 designs .*\(1 invalid, 2 with none in the speed range "
                       r"0\.1-6 m/s\); choose nan='drop' .*drop the 3 of 1024 base samples"):  # fmt: skip
        sobol_indices(r, "critical_speed/divergence")
    problem = {"num_vars": 3, "names": list(BOUNDS), "bounds": [list(b) for b in BOUNDS.values()]}
    kept = np.delete(y.reshape(N, 8), [0, 2, 5], axis=0).ravel()
    dropped = sobol_indices(r, "critical_speed/divergence", nan="drop", seed=3)
    want = salib_analyze.analyze(problem, kept, seed=np.random.default_rng(3))
    assert dropped.n_base == N - 3 and dropped.n_base_dropped == 3
    assert [dropped[k]["ST"] for k in BOUNDS] == pytest.approx(list(want["ST"]), abs=1e-12)
    filled = sobol_indices(r, "critical_speed/divergence", nan=6.0, seed=3)
    want = salib_analyze.analyze(problem, np.where(np.isnan(y), 6.0, y), seed=np.random.default_rng(3))
    assert [filled[k]["S1"] for k in BOUNDS] == pytest.approx(list(want["S1"]), abs=1e-12)
    with pytest.raises(ValueError, match="nan must be 'raise', 'drop' or a finite number"):
        sobol_indices(r, "critical_speed/divergence", nan="zero")


def test_refuses_files_not_sampled_with_saltelli_incomplete_or_without_the_quantity(copy):
    with pytest.raises(SpecError, match=r"'critical_speed/fixed' is not a per-design quantity of product; expected "
                       r"one of: critical_speed/divergence, stable_width/default"):  # fmt: skip
        sobol_indices(copy, "critical_speed/fixed")
    with h5py.File(copy, "r+") as f:
        survey = json.loads(f.attrs["survey"])
        f.attrs["survey"] = json.dumps(survey | {"sampling": {"method": "sobol", "count": 8192, "seed": 11}})
    with pytest.raises(ValueError, match=r"sampled with method 'sobol'; Sobol indices need .*method = \"saltelli\""):
        sobol_indices(copy, "critical_speed/divergence")
    with h5py.File(copy, "r+") as f:
        f.attrs["survey"] = json.dumps(survey)
        f.attrs["stage"] = "running"
        f["chunks/complete"][1] = 0
    with pytest.raises(ValueError, match=r"incomplete \(3 of 4 chunks computed\); finish it first: .* --resume"):
        sobol_indices(copy, "critical_speed/divergence")


def test_refuses_designs_not_in_saltelli_order(copy):
    with h5py.File(copy, "r+") as f:
        f["designs/a"][1] += 0.01  # AB_1 of block 0 no longer has the A row's other columns: fine; its own
        f["designs/b"][1] += 0.01  # column b must equal A's b: now it does not
    with pytest.raises(ValueError, match="not a Saltelli design of N = 1024 base samples over 3 parameters"):
        sobol_indices(copy, "critical_speed/divergence")


def test_cli_prints_plots_and_stores_the_indices_and_a_second_run_replaces_them(copy, tmp_path, capsys):
    stale = SobolIndices("critical_speed/divergence", {"c": dict.fromkeys(("S1", "ST", "S1_conf", "ST_conf"), 0.5)}, 4)
    store_sobol_indices(copy, stale)
    assert list(read_sobol_indices(copy, "critical_speed/divergence")) == ["c"]
    png = tmp_path / "fig" / "sobol.png"
    assert main(["sensitivity", str(copy), "--quantity", "critical_speed/divergence", "--png", str(png)]) == 0
    out = capsys.readouterr().out
    rows = [row.split("|")[1].strip() for row in out.splitlines() if row.startswith("| ") and "parameter" not in row]
    assert rows == ["a", "b", "c"], out  # sorted by ST
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    want = sobol_indices(copy, "critical_speed/divergence")
    assert dict(read_sobol_indices(copy, "critical_speed/divergence")) == dict(want)  # the stale group is gone
    with h5py.File(copy, "r") as f:
        g = f["sensitivity/critical_speed/divergence"]
        assert [n.decode() for n in g["parameter"][()]] == ["a", "b", "c"]
        assert g["ST"].attrs["units"] == "1" and "total-order Sobol index" in g["ST"].attrs["meaning"]
        assert g.attrs["quantity"] == "critical_speed/divergence" and g.attrs["n_base"] == N
    # The file stays a survey file and a netCDF-4 file: the group has its own dimension "parameter".
    assert open_survey(copy).designs["critical_speed"]["divergence"].shape == (N * 8,)
    with jaxmoto.open_survey(copy, xarray=True) as tree:
        node = tree["sensitivity/critical_speed/divergence"]
        assert node["S1"].dims == ("parameter",) and list(node["parameter"].values) == ["a", "b", "c"]
    import netCDF4  # netCDF-C reads the group too

    with netCDF4.Dataset(copy) as nc:
        g = nc["sensitivity/critical_speed/divergence"]
        assert g["ST"].dimensions == ("parameter",) and list(g["parameter"][:]) == ["a", "b", "c"]
    assert main(["sensitivity", str(copy), "--quantity", "critical_speed/divergence", "--png", str(png)]) == 0
    with h5py.File(copy, "r") as f:
        assert list(f["sensitivity/critical_speed"]) == ["divergence"]


def test_cli_errors_are_one_line_with_status_2_and_the_store_takes_the_writer_lock(copy, capsys):
    assert main(["sensitivity", str(copy), "--quantity", "critical_speed/divergence", "--nan", "zero"]) == 2
    assert capsys.readouterr().err.strip() == "error: --nan takes raise, drop or a number, got 'zero'"
    assert main(["sensitivity", str(copy.with_name("none.h5")), "--quantity", "critical_speed/divergence"]) == 2
    assert "no such file" in capsys.readouterr().err
    s = sobol_indices(copy, "critical_speed/divergence")
    with writer_lock(copy), pytest.raises(SurveyFileLocked, match="being written by another process"):
        store_sobol_indices(copy, s)


def test_the_sensitivity_showcase_varies_every_table_1_parameter_by_20_percent(monkeypatch):
    # surveys/sensitivity.py (README, issue 11 showcase 1) at the spec level; running it takes minutes.
    import importlib.util
    from pathlib import Path

    surveys = Path(__file__).resolve().parents[1] / "surveys"
    monkeypatch.syspath_prepend(str(surveys))
    loader = importlib.util.spec_from_file_location("sensitivity_showcase", surveys / "sensitivity.py")
    job = importlib.util.module_from_spec(loader)
    loader.loader.exec_module(job)
    spec = job.make_spec(False)
    table1 = jaxmoto.weir_125cc().to_dict()
    derived = {"H", "j", "Z1", "c1"}  # jaxmoto.yeh_chen.consistent recomputes them from the others
    assert set(spec.consistent) == derived and spec.sampling.method == "saltelli"
    assert set(spec.varied) == set(table1) - derived - {"B", "g"}  # B = 0 in Table 1; g is not in it
    for a in spec.parameters:
        assert sorted((a.min / table1[a.name], a.max / table1[a.name])) == pytest.approx([0.8, 1.2], rel=1e-12)
    assert spec.n_designs == job.BASE_SAMPLES * (2 * 25 + 2)
