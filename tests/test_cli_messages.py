"""Bad input and awkward output paths as a new user meets them (issue 21): one line, the right exit
status, nothing left behind."""

import errno
import json
import warnings

import filelock
import h5py
import pytest

import jaxmoto.survey.run as run
from jaxmoto.cli import EXIT_IO_ERROR, main
from jaxmoto.outputs.optimisation_schema import OPTIMISATION_KIND
from jaxmoto.survey.spec import SpecError, SurveySpec


@pytest.fixture(scope="module")
def spec_file(tmp_path_factory, cli_spec_toml):
    path = tmp_path_factory.mktemp("spec") / "cli.toml"
    path.write_text(cli_spec_toml)
    return path


def _one_line(capsys):
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.startswith("error:")]
    assert len(lines) == 1 and "Errno" not in err, err
    return err


def test_an_existing_directory_as_out_is_exit_2_saying_so_and_leaves_no_lock(spec_file, tmp_path, capsys):
    folder = tmp_path / "somedir"
    folder.mkdir()
    assert main(["survey", str(spec_file), "--out", str(folder), "--overwrite", "--no-progress"]) == 2
    err = _one_line(capsys)
    assert f"{folder} is a directory" in err and "free space" not in err
    assert not (tmp_path / "somedir.lock").exists()


@pytest.mark.parametrize(("options", "message"), [
    (["--resume", "--overwrite"], "--resume and --overwrite contradict each other"),
    (["--workers", "0"], "--workers takes a positive number"),
    (["--chunk", "0"], "chunk"),
])  # fmt: skip
def test_contradictory_or_zero_options_are_refused_before_anything_runs(options, message, spec_file, tmp_path,
                                                                          capsys):  # fmt: skip
    out = tmp_path / "x.h5"
    assert main(["survey", str(spec_file), "--out", str(out), "--no-progress", *options]) == 2
    err = _one_line(capsys)
    assert message in err and "chunks of" not in err, err  # no header line counting chunks first
    assert not out.exists() and not (tmp_path / "x.h5.lock").exists()


def test_a_read_only_output_folder_is_one_line_naming_it_with_exit_74(spec_file, tmp_path, capsys, monkeypatch):
    def read_only(self, *args, **kwargs):  # what a read-only filesystem answers (root ignores chmod)
        raise OSError(errno.EROFS, "Read-only file system", str(self.lock_file))

    monkeypatch.setattr(filelock.FileLock, "acquire", read_only)
    assert main(["survey", str(spec_file), "--out", str(tmp_path / "good3.h5"), "--no-progress"]) == EXIT_IO_ERROR
    err = _one_line(capsys)
    assert f"cannot write in {tmp_path}: Read-only file system (EROFS)" in err and ".lock" not in err, err


def test_a_new_output_folder_is_created_and_the_header_says_so(spec_file, tmp_path, capsys, monkeypatch):
    def stop(*args, **kwargs):
        raise ValueError("stopped here")

    monkeypatch.setattr(run, "run_survey", stop)
    out = tmp_path / "new" / "deeper" / "x.h5"
    assert main(["survey", str(spec_file), "--out", str(out), "--no-progress"]) == 2
    assert f"-> {out} (creating the folder {out.parent})" in capsys.readouterr().err


def test_an_unreachable_dask_scheduler_fails_before_the_file_is_created(spec_file, tmp_path):
    dask = pytest.importorskip("dask")
    from jaxmoto.executors.dask import DaskExecutor

    out = tmp_path / "ws.h5"
    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}), \
            pytest.raises(RuntimeError, match=r"cannot reach the Dask scheduler at tcp://127\.0\.0\.1:9"):  # fmt: skip
        run.run_survey(
            SurveySpec.from_toml(spec_file), out, executor=DaskExecutor(scheduler="tcp://127.0.0.1:9"), progress=False
        )
    assert not out.exists() and not (tmp_path / "ws.h5.creating").exists()


def test_rerun_followed_by_the_spec_says_what_happened(capsys):
    with pytest.raises(SystemExit) as info:
        main(["survey", "--rerun", "save", "mine.toml"])
    err = capsys.readouterr().err
    assert info.value.code == 2
    assert "--rerun took 'mine.toml' as its argument" in err and "mine.toml --rerun save" in err, err


def test_a_model_module_that_raises_on_import_is_named(tmp_path, monkeypatch):
    (tmp_path / "boom_model.py").write_text("raise RuntimeError('boom at import')\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = {"name": "b", "model": "boom_model:MODEL", "speeds": {"start": 1.0, "stop": 10.0, "count": 4},
            "sampling": {"method": "grid"}, "parameters": {}}  # fmt: skip
    with pytest.raises(ValueError, match="the model module 'boom_model' failed on import: RuntimeError: boom at imp"):
        SurveySpec.from_dict(spec)


def _toml(spec_file, tmp_path, extra):
    path = tmp_path / "s.toml"
    path.write_text(spec_file.read_text().replace('[sampling]\nmethod = "grid"', extra))
    return path


def test_a_sobol_count_that_is_not_a_power_of_two_warns(tmp_path):
    def sobol(n):
        path = tmp_path / f"sobol{n}.toml"
        path.write_text(
            f'name = "s"\nmodel = "yeh_chen_1990"\n[speeds]\nstart = 2.0\nstop = 30.0\ncount = 12\n'
            f'[sampling]\nmethod = "sobol"\ncount = {n}\n[parameters]\nt = {{ min = 0.05, max = 0.11 }}\n'
        )
        return SurveySpec.from_toml(path)

    with pytest.warns(UserWarning, match=r"sampling\.count = 100: Sobol points are balanced only for a power of two"):
        sobol(100)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sobol(128)


def test_an_unknown_parameter_in_rerun_map_is_named_as_unknown(spec_file, tmp_path):
    path = _toml(spec_file, tmp_path, '[sampling]\nmethod = "grid"\n[rerun]\nmap = ["eps", "trail"]')
    with pytest.raises(SpecError, match=r"rerun\.map: unknown parameter trail; the yeh_chen_1990 parameters are"):
        SurveySpec.from_toml(path)


def test_inspect_recognises_an_optimisation_file_and_summarises_it(tmp_path, capsys):
    path = tmp_path / "o.optimize.h5"
    with h5py.File(path, "w") as f:  # the attributes write_result stores (jaxmoto.optimization.store)
        f.attrs.update({"file_kind": OPTIMISATION_KIND, "model": "yeh_chen_1990",
                        "survey": json.dumps({"name": "widest", "speeds": {"start": 1.0, "stop": 40.0}}),
                        "objective": "maximise stable_width/free", "quantity": "stable_width/free",
                        "value": 30.5, "independent_value": 30.5000001, "tolerance": 1e-6,
                        "best": json.dumps({"t": 0.1}), "n_sampled": 64, "n_sampled_feasible": 60})  # fmt: skip
    assert main(["inspect", str(path)]) == 0
    out = capsys.readouterr().out
    assert f"{path}: optimisation of survey widest (yeh_chen_1990)" in out
    assert "best stable_width/free = 30.5 (independent route 30.5000001" in out and "t = 0.1" in out
    assert "60 of 64 sampled designs feasible" in out


@pytest.mark.parametrize("command", ["survey", "optimize"])
def test_both_commands_parse_their_sink_options_alike(spec_file, tmp_path, capsys, command):
    path = spec_file
    out = str(tmp_path / "x.h5")
    assert main([command, str(path), "--out", out, "--rerun", "save", "--rerun-bind", "0.0.0.0"]) == 2
    assert capsys.readouterr().err == "error: --rerun-bind needs --rerun spawn (only a spawned viewer listens)\n"
    assert main([command, str(path), "--out", out, "--rerun", "serve"]) == 2
    assert capsys.readouterr().err == "error: --rerun takes save, spawn [PORT], or connect [URL]\n"
    assert main([command, str(path), "--out", out, "--rerun", "spawn", "not-a-port"]) == 2
    assert "spawn mode: target must be a port number in 1..65535, got 'not-a-port'" in capsys.readouterr().err


def test_bench_without_the_source_tree_says_where_the_benchmark_lives(tmp_path, capsys, monkeypatch):
    import jaxmoto.cli

    (tmp_path / "site-packages" / "jaxmoto").mkdir(parents=True)  # an installed package: no benchmarks/ beside it
    monkeypatch.setattr(jaxmoto.cli, "__file__", str(tmp_path / "site-packages" / "jaxmoto" / "cli.py"))
    assert main(["bench", "--shapes", "none"]) == 2
    err = capsys.readouterr().err
    assert "runs benchmarks/bench.py of jaxmoto's source tree, which this installation" in err
    assert "run it from a clone of the repository" in err
