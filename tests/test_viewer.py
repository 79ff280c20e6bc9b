"""Where a spawned rerun viewer listens (jaxmoto.outputs.viewer, SurveyStream mode "spawn", --rerun-bind).

Every connection these tests open goes to one of this machine's own addresses, with a timeout.
"""

from __future__ import annotations

import ipaddress
import shutil
import socket
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("rerun")
psutil = pytest.importorskip("psutil")

from jaxmoto.outputs import viewer  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def own_non_loopback_ipv4() -> list[str]:
    """This machine's IPv4 addresses outside 127/8 (from ``ip -4 addr`` and the host name)."""
    found = set()
    if shutil.which("ip"):
        out = subprocess.run(["ip", "-4", "-o", "addr", "show"], capture_output=True, text=True, timeout=10).stdout
        found |= {line.split()[3].split("/")[0] for line in out.splitlines() if " inet " in line}
    try:
        found |= {ai[4][0] for ai in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
    except OSError:
        pass
    return sorted(a for a in found if not ipaddress.ip_address(a).is_loopback)


def reachable(host: str, port: int) -> bool:
    """True if a TCP connection to host:port is accepted, False if it is refused (or times out)."""
    try:
        with socket.create_connection((host, port), timeout=2.0):
            return True
    except OSError:
        return False


def listening_addresses(pid: int) -> set[tuple[str, int]]:
    """(address, port) of every TCP socket that process ``pid`` and its children listen on."""
    proc = psutil.Process(pid)
    out = set()
    for p in [proc, *proc.children(recursive=True)]:
        for c in p.net_connections(kind="tcp"):
            if c.status == psutil.CONN_LISTEN:
                out.add((c.laddr.ip, c.laddr.port))
    return out


@pytest.fixture
def started():
    """Viewers a test starts; stopped afterwards whatever happens."""
    viewers = []
    yield viewers
    for v in viewers:
        v.stop()
        v.log_path.unlink(missing_ok=True)


def test_spawned_survey_viewer_is_reachable_on_loopback_only(started, stream_survey):
    from jaxmoto.outputs.rerun import SurveyStream
    from jaxmoto.survey.kernel import compute_chunk
    from jaxmoto.survey.spec import SurveySpec

    spec = SurveySpec.from_dict(stream_survey(rerun={"root_loci": [0, 5, 13]}))  # test_stream's survey
    port = _free_port()
    stream = SurveyStream("spawn", str(port))
    stream.start(spec, "unused.h5")
    started.append(stream.viewer)
    stream.log_chunk(0, compute_chunk(spec, 0)[0], done=1, elapsed=0.5)
    stream.close()

    assert stream.viewer.process.poll() is None  # it outlives the run, as rerun.spawn's does
    assert reachable("127.0.0.1", port)
    others = own_non_loopback_ipv4()
    for addr in others:
        assert not reachable(addr, port), f"viewer reachable on {addr}:{port}"
    if not others:  # nothing to try from outside loopback: the command line says where it binds
        args = stream.viewer.process.args
        assert args[args.index("--bind") + 1] == "127.0.0.1"
    assert listening_addresses(stream.viewer.process.pid) == {("127.0.0.1", port)}  # and nothing else


def test_rerun_bind_opens_the_viewer_to_the_address_asked_for(started):
    # The counterpart of the test above: bound to every interface, the same checks see it, so
    # they can tell the two apart.
    others = own_non_loopback_ipv4()
    if not others:
        pytest.skip("this machine has no non-loopback IPv4 address")
    port = _free_port()
    v = viewer.start_viewer(port, "0.0.0.0")
    started.append(v)
    assert listening_addresses(v.process.pid) == {("0.0.0.0", port)}
    assert reachable(others[0], port)


def test_a_taken_port_is_a_runtime_error_naming_it():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        with pytest.raises(RuntimeError, match=f"port {port} on 127.0.0.1 is taken"):
            viewer.start_viewer(port)


def test_a_missing_executable_is_a_runtime_error_naming_it(monkeypatch, tmp_path):
    monkeypatch.setenv("RERUN_CLI_PATH", str(tmp_path / "no-rerun"))
    with pytest.raises(RuntimeError, match=r"RERUN_CLI_PATH=.*no-rerun"):
        viewer.start_viewer(_free_port())


def test_bad_bind_or_port_is_a_value_error_naming_it():
    from jaxmoto.outputs.rerun import SurveyStream

    with pytest.raises(ValueError, match="'localhost-ish'"):
        SurveyStream("spawn", bind="localhost-ish")
    with pytest.raises(ValueError, match="needs mode 'spawn', not 'save'"):
        SurveyStream("save", bind="127.0.0.1")
    with pytest.raises(ValueError, match="70000"):
        SurveyStream("spawn", "70000")
    assert SurveyStream("spawn").bind == "127.0.0.1"


def test_cli_rerun_bind_needs_spawn():
    from jaxmoto import cli

    args = cli._parser().parse_args(
        ["survey", str(ROOT / "surveys" / "rake_trail.toml"), "--rerun", "save", "--rerun-bind", "0.0.0.0"]
    )
    with pytest.raises(ValueError, match="--rerun-bind needs --rerun spawn"):
        cli._survey(args)
