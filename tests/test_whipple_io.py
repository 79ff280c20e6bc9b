"""Reading BicycleParameters parameter files (jaxmoto.whipple.bicycleparameters).

The files are written here, in the formats BicycleParameters uses (``name = value+/-unc``
benchmark text files and YAML parameter sets, flat or in the ``ParameterSet.to_yaml``
layout), with the numbers of Meijaard et al. (2007), Table 1.  The critical speeds of what
is read are checked against the published weave and capsize speeds, an outside reference.
"""

from __future__ import annotations

import math

import pytest

from jaxmoto import whipple as W
from jaxmoto.whipple import bicycleparameters as wio

WEAVE_SPEED = 4.29238253634111  # m/s, Meijaard et al. (2007)
CAPSIZE_SPEED = 6.02426201538837  # m/s
SPEED_ATOL = 1e-8  # m/s, as in tests/test_whipple.py
#: Table 1 uncertainties written into the text file for a few entries (made up, plausible).
UNCERTAIN = {"IBxx": 0.1, "mB": 0.5, "IHxz": 0.0002, "c": 0.001}


def benchmark_text(values=None, *, extra_lines=(), drop=()) -> str:
    """The Table 1 bicycle as a BicycleParameters benchmark text file."""
    values = dict(W.MEIJAARD_2007 if values is None else values)
    lines = ["# Meijaard et al. (2007) Table 1, as BicycleParameters writes it", ""]
    for name, value in values.items():
        if name in drop:
            continue
        unc = UNCERTAIN.get(name)
        lines.append(f"{name} = {value!r}" + (f"+/-{unc!r}" if unc is not None else ""))
    lines.extend(extra_lines)
    return "\n".join(lines) + "\n"


@pytest.fixture
def write(tmp_path):
    def _write(name: str, text: str):
        path = tmp_path / name
        path.write_text(text, encoding="utf-8")
        return path

    return _write


def assert_published_speeds(p):
    speeds = W.critical_speeds(p)
    assert speeds["weave"] == pytest.approx(WEAVE_SPEED, abs=SPEED_ATOL)
    assert speeds["capsize"] == pytest.approx(CAPSIZE_SPEED, abs=SPEED_ATOL)


def one_line_error(excinfo) -> str:
    message = str(excinfo.value)
    assert "\n" not in message
    return message


# ---------------------------------------------------------------------------------------
# Benchmark text files


def test_benchmark_text_reads_back_exactly_the_table_1_bicycle(write):
    path = write("BenchmarkBenchmark.txt", benchmark_text())
    assert wio.read_bicycleparameters(path) == W.meijaard_2007()


def test_benchmark_text_gives_the_published_critical_speeds(write):
    assert_published_speeds(wio.read_bicycleparameters(write("BenchmarkBenchmark.txt", benchmark_text())))


def test_benchmark_text_returns_nominal_values_and_uncertainties(write):
    path = write("b.txt", benchmark_text())
    values, uncertainties, metadata = wio.read_benchmark_text(path)
    assert values == W.MEIJAARD_2007
    assert uncertainties == {name: UNCERTAIN.get(name, 0.0) for name in W.PARAMETER_NAMES}
    assert metadata == {}
    p, u = wio.read_bicycleparameters(path, with_uncertainties=True)
    assert p == W.meijaard_2007() and u == uncertainties


@pytest.mark.parametrize(
    ("text", "value", "unc"),
    [
        ("0.08", 0.08, 0.0),
        ("0.08+/-0.0", 0.08, 0.0),
        ("0.08 +/- 0.01", 0.08, 0.01),
        ("-0.9+/-0", -0.9, 0.0),
        ("0.00493851583989+/-2.83090548638e-05", 0.00493851583989, 2.83090548638e-05),
        ("(4.94+/-0.03)e-03", 4.94e-3, 0.03e-3),
        ("0.08±0.01", 0.08, 0.01),
        ("0.1+/-0.03, 0.3+/-0.04", 0.2, 0.025),
    ],
)
def test_benchmark_text_value_forms_bicycleparameters_writes_are_parsed(write, text, value, unc):
    values, uncertainties, _ = wio.read_benchmark_text(write("v.txt", f"x = {text}  # trailing comment\n"))
    assert values["x"] == pytest.approx(value, rel=1e-15)
    assert uncertainties["x"] == pytest.approx(unc, rel=1e-12, abs=1e-300)


def test_benchmark_text_axisymmetric_wheel_and_symmetry_extras_are_accepted(write):
    extras = ["IRzz = 0.0603+/-0.0", "IFzz = 0.1405", "yB = 0.0+/-0.0", "yH = 0.0", "IBxy = 0.0", "v = 5.0"]
    path = write("SilverBenchmark.txt", benchmark_text(extra_lines=extras))
    assert wio.read_bicycleparameters(path) == W.meijaard_2007()


def test_benchmark_text_split_fork_parts_are_ignored_when_they_add_up_to_the_front_frame(write):
    extras = ["mG = 3.0+/-0.01", "mS = 1.0+/-0.01", "xG = 0.8", "zG = -1.1", "IGxx = 0.05", "ISxz = 0.001"]
    path = write("RigidBenchmark.txt", benchmark_text(extra_lines=extras))
    assert wio.read_bicycleparameters(path) == W.meijaard_2007()


def test_benchmark_text_wheel_inertia_equal_within_its_uncertainty_is_accepted(write):
    path = write("b.txt", benchmark_text(extra_lines=["IRzz = 0.0605+/-0.0003"]))
    assert wio.read_bicycleparameters(path) == W.meijaard_2007()


# ---------------------------------------------------------------------------------------
# YAML parameter sets


def yaml_values(values=None, indent="") -> str:
    values = W.MEIJAARD_2007 if values is None else values
    return "".join(f"{indent}{name}: {value!r}\n" for name, value in values.items())


def test_flat_yaml_reads_back_exactly_the_table_1_bicycle_with_the_published_speeds(write):
    path = write("benchmark-benchmark.yml", "# flat layout, as benchmark-browser.yml\n" + yaml_values() + "v: 5.0\n")
    p = wio.read_bicycleparameters(path)
    assert p == W.meijaard_2007()
    assert_published_speeds(p)


def test_to_yaml_layout_reads_back_the_values_and_keeps_the_metadata(write):
    text = (
        "parameterization: benchmark  # the set of symbols\n"
        "parameters: benchmark\n"
        "rider: true\n"
        "description: |\n"
        "  The benchmark bicycle of Meijaard et al. (2007).\n"
        "values:\n" + yaml_values(indent="  ")
    )
    path = write("benchmark-benchmark.yaml", text)
    values, uncertainties, metadata = wio.read_yaml(path)
    assert values == W.MEIJAARD_2007
    assert set(uncertainties.values()) == {0.0}
    assert metadata["parameterization"] == "benchmark" and metadata["rider"] is True
    p = wio.read_bicycleparameters(path)
    assert p == W.meijaard_2007()
    assert_published_speeds(p)


def test_yaml_exponent_without_a_dot_is_read_as_a_number(write):
    # PyYAML (YAML 1.1) loads 1e-05 as the string '1e-05'.
    values, _, _ = wio.read_yaml(write("e.yml", "IHxz: -756e-5\nmB: 85\n"))
    assert values == {"IHxz": -0.00756, "mB": 85.0}


def test_format_is_detected_by_content_when_the_extension_says_nothing(write):
    assert wio.read_bicycleparameters(write("bench.par", benchmark_text())) == W.meijaard_2007()
    assert wio.read_bicycleparameters(write("bench.set", yaml_values())) == W.meijaard_2007()


# ---------------------------------------------------------------------------------------
# Errors: one line, naming the problem


def test_missing_parameter_is_an_error_listing_it(write):
    path = write("b.txt", benchmark_text(drop=("IHxz", "mF")))
    with pytest.raises(ValueError, match=r"missing Whipple parameter\(s\) IHxz mF$") as excinfo:
        wio.read_bicycleparameters(path)
    assert str(path) in one_line_error(excinfo)


def test_unknown_parameter_is_an_error_naming_it(write):
    path = write("b.txt", benchmark_text(extra_lines=["mD = 1.5+/-0.1", "lambda = 0.3"]))
    with pytest.raises(ValueError, match=r"unknown parameter name\(s\) 'mD', 'lambda' \(did you mean 'lam'\?\)") as e:
        wio.read_bicycleparameters(path)
    one_line_error(e)


def test_rear_wheel_not_axisymmetric_is_an_error(write):
    path = write("b.txt", benchmark_text(extra_lines=["IRzz = 0.07+/-0.001"]))
    with pytest.raises(ValueError, match=r"IRzz = 0\.07\+/-0\.001 but IRxx = 0\.0603\+/-0\.0 \(must be equal\)") as e:
        wio.read_bicycleparameters(path)
    assert "axisymmetric" in one_line_error(e)


def test_asymmetric_bicycle_is_an_error(write):
    path = write("b.yml", yaml_values() + "IBxy: 0.3\n")
    with pytest.raises(ValueError, match=r"IBxy = 0\.3\+/-0\.0 but it must be 0") as e:
        wio.read_bicycleparameters(path)
    one_line_error(e)


def test_split_fork_parts_that_do_not_add_up_to_the_front_frame_are_an_error(write):
    path = write("b.txt", benchmark_text(extra_lines=["mG = 3.0", "mS = 2.0"]))
    with pytest.raises(ValueError, match=r"mH = 4\.0 but the split-fork parts give mG \+ mS = 5\.0") as e:
        wio.read_bicycleparameters(path)
    one_line_error(e)


@pytest.mark.parametrize(
    ("line", "pattern"),
    [
        ("IBxx 9.2", r"b\.txt:4: malformed line 'IBxx 9\.2'"),
        ("IBxx = 9.2+-0.1", r"b\.txt:4: malformed value '9\.2\+-0\.1' for IBxx"),
        ("IBxx = ", r"b\.txt:4: malformed value '' for IBxx"),
        ("IBxx = nan", r"b\.txt:4: malformed value 'nan' for IBxx"),
        ("w = 1.0", r"b\.txt:4: w is given twice"),
    ],
)
def test_malformed_text_line_is_an_error_giving_file_and_line(write, line, pattern):
    path = write("b.txt", "# header\n\nw = 1.02\n" + line + "\n")
    with pytest.raises(ValueError, match=pattern) as e:
        wio.read_benchmark_text(path)
    one_line_error(e)


@pytest.mark.parametrize(
    ("text", "pattern"),
    [
        ("w: [1.02\n", r"not valid YAML"),
        ("- 1.02\n", r"expected a YAML mapping"),
        ("w: true\n", r"w = True is not a number"),
        ("w: 1.02+/-0.01\n", r"w = '1\.02\+/-0\.01' is not a number"),
        ("model: Meijaard2007Model\nvalues:\n  w: 1.02\n", r"unknown top-level key\(s\) 'model'"),
        ("parameterization: Moore2012\nvalues:\n  w: 1.02\n", r"parameterization 'Moore2012' is not the benchmark"),
    ],
)
def test_malformed_yaml_is_an_error_naming_the_problem(write, text, pattern):
    with pytest.raises(ValueError, match=pattern) as e:
        wio.read_yaml(write("bad.yml", text))
    one_line_error(e)


@pytest.mark.parametrize("name", ["NoSuchBenchmark.txt", "no-such.yml", "no-such"])
def test_nonexistent_file_is_an_error_naming_it(tmp_path, name):
    path = tmp_path / name
    with pytest.raises(FileNotFoundError, match="no such BicycleParameters parameter file") as e:
        wio.read_bicycleparameters(path)
    assert str(path) in one_line_error(e)


def test_read_values_are_python_floats_so_whipple_validation_reports_them(write):
    path = write("b.txt", benchmark_text({**W.MEIJAARD_2007, "mR": -1.0}))
    p = wio.read_bicycleparameters(path)
    assert isinstance(p.mR, float) and all(math.isfinite(v) for v in p.to_dict().values())
    with pytest.raises(ValueError, match=r"mR = -1\.0 kg"):
        W.critical_speeds(p)
