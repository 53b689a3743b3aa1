"""The remote-controller protocol: the wire format, a served controller bit for bit equal
to the in-process one, and every fault a client can make, each a failed run naming the
client and the step, with the trace so far kept."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from oacfw.errors import ParameterError
from oacfw.remote import EndpointError, serve
from oacfw.remote.errors import PeerClosedError
from oacfw.remote.transport import listen, parse_endpoint
from oacfw.remote.wire import (HEADER_SIZE, PROTOCOL_VERSION, Frame, MsgType, command_fields,
                               message, parse_header, step_fields)
from oacfw.runner import run
from oacfw.trace import RunData

sys.path.insert(0, str(Path(__file__).parent))
from fresh import run_fresh  # noqa: E402
from remote_clients import Hold  # noqa: E402

TESTS = Path(__file__).parent
SHORT = {"name": "drdo", "params": {"duration": 0.05}}  # 50 steps


def served(tmp_path, factory, name="c.sock"):
    """Serve ``factory`` in a thread (one session); its endpoint."""
    ep = f"unix://{tmp_path / name}"
    ready = threading.Event()
    threading.Thread(target=serve, args=(factory, ep), daemon=True,
                     kwargs=dict(max_sessions=1, on_ready=lambda _: ready.set())).start()
    assert ready.wait(10)
    return ep


def raw_server(tmp_path, answer):
    """A hand-made client at a Unix endpoint: ``answer(mtype, step, body) -> bytes`` (None:
    say nothing) for each message it gets; its endpoint."""
    ep = parse_endpoint(f"unix://{tmp_path / 'raw.sock'}")
    sock = listen(ep)

    def loop():
        conn, _ = sock.accept()
        with conn:
            while True:
                data = conn.recv(1 << 16)
                if not data:
                    return
                h = parse_header(data)
                reply = answer(h.mtype, h.step, data[HEADER_SIZE:])
                if reply is not None:
                    conn.send(reply)

    threading.Thread(target=loop, daemon=True).start()
    return ep.text


def welcome(version=PROTOCOL_VERSION):
    return message(MsgType.WELCOME, 0, json.dumps({"name": "raw", "version": "0.1"}).encode(),
                   version)


def remote(endpoint=None, command=None, scenario=SHORT, **params):
    p = dict(params)
    if endpoint:
        p["endpoint"] = endpoint
    if command is not None:
        p["command"] = command
    return {"controller": {"name": "remote", "params": p}, "scenario": scenario,
            "save_trace": False}


# --- the format -----------------------------------------------------------------------------
def test_a_frame_writes_each_field_at_its_documented_offset_in_little_endian_float64():
    fields = step_fields(2, kinematics=True)
    f = Frame(MsgType.STEP, fields)
    f.v["q"][:] = np.arange(7.0)
    f.v["closest_jacobian"][1, 2, 6] = -4.5
    f.set_step(77)
    h = parse_header(f.buf)
    assert (h.version, h.mtype, h.step, h.length) == (PROTOCOL_VERSION, MsgType.STEP, 77,
                                                      len(f.buf) - HEADER_SIZE)
    body = np.frombuffer(bytes(f.buf[HEADER_SIZE:]), "<f8")
    assert body[2:9].tolist() == list(range(7))  # t, dt, then q
    assert body[-1 - 3 * 7 - 0 * 1] == 0.0 and body[-1] == -4.5  # last: jacobian (N-1, 2, 6)
    assert body.size == 2 + 14 + 21 + 8 * 2 + 3 + 9 + 42 + 14 + 29 * 2
    assert len(Frame(MsgType.COMMAND, command_fields(3)).buf) == HEADER_SIZE + 8 * (18 + 11 * 3)


def test_a_message_without_the_magic_is_refused_by_name():
    with pytest.raises(ValueError, match="OACF"):
        parse_header(b"HTTP/1.1 200 OK\r\n\r\n")


@pytest.mark.parametrize("text", ["tcp://10.0.0.1:5555", "tcp://localhost:0", "ipc://x",
                                  "unix://relative.sock", "5555"])
def test_an_endpoint_off_loopback_or_malformed_is_a_parameter_error_naming_it(text):
    with pytest.raises(ParameterError, match="controller.endpoint"):
        run(remote(endpoint=text))


def test_neither_command_nor_endpoint_is_a_parameter_error_naming_both():
    with pytest.raises(ParameterError, match="controller.command.*controller.endpoint"):
        run(remote())


@pytest.mark.parametrize("command", [[], "", "  ", "serve 'unclosed", [""]])
def test_an_empty_or_unsplittable_command_is_a_parameter_error_naming_it(command):
    with pytest.raises(ParameterError, match="controller.command"):
        run(remote(command=command))


# --- proof: served = in-process, bit for bit ------------------------------------------------
@pytest.mark.slow
def test_flacco_served_from_another_process_is_bit_identical_to_in_process_over_drdo(tmp_path):
    cmd = [sys.executable, "-m", "oacfw.remote", "serve", "--controller", "flacco"]
    scenario = {"name": "drdo"}
    here = run({"controller": {"name": "flacco"}, "scenario": scenario}, tmp_path / "here")
    there = run({"controller": {"name": "remote", "params": {"command": cmd}},
                 "scenario": scenario}, tmp_path / "there")
    assert here.status == there.status == "completed"
    assert there.n_steps == here.n_steps == 10_000
    assert there.metrics == here.metrics
    a, b = RunData.load(tmp_path / "here").trace, RunData.load(tmp_path / "there").trace
    assert sorted(a.keys()) == sorted(b.keys())
    for col in a.keys():  # meta names the controller; compute_us is the clock's
        if col not in ("meta", "compute_us"):
            x, y = a[col], b[col]
            assert x.dtype == y.dtype and np.array_equal(x, y, equal_nan=x.dtype.kind == "f"), col
    prov = there.controller.provenance
    assert prov["client_name"] == "oacfw:flacco" and prov["protocol_version"] == 1
    stored = json.loads((tmp_path / "there" / "result.json").read_text())
    assert stored["controller"]["provenance"]["client_version"] == prov["client_version"]


# --- faults -------------------------------------------------------------------------------
def failed(result, step, *words):
    assert result.status == "failed", result
    err = result.error
    assert err.step == step, err
    for w in words:
        assert w in err.message, err.message
    if step is not None:
        assert result.n_steps == step  # the steps before the fault are kept
    return err


@pytest.mark.parametrize("spin_us", [0.0, 1e6])
def test_a_client_that_crashes_mid_episode_fails_the_run_naming_it_step_and_exit_code(
        monkeypatch, spin_us):
    monkeypatch.setenv("PYTHONPATH", str(TESTS))
    cmd = [sys.executable, "-m", "oacfw.remote", "serve", "--session", "remote_clients:Hold"]
    res = run(remote(command=cmd, spin_us=spin_us, params={"fault": "crash", "at": 7}))
    # a spin on oacfw's end (here up to 1 s) ends at the hang-up, not at its deadline
    assert res.phase_times.episode_s < 0.9
    err = failed(res, 7, "'hold 1.0'", "at step 7", "closed the connection", "code 3")
    assert err.type == "RemoteControllerError" and err.phase == "episode"
    # the next run goes on as if nothing happened (a sweep's next job)
    assert run(remote(command=cmd)).status == "completed"


@pytest.mark.parametrize("spin_us", [0.0, 2000.0])
def test_a_client_that_hangs_past_the_step_timeout_fails_the_run_at_that_step(tmp_path,
                                                                              spin_us):
    ep = served(tmp_path, Hold)  # (with spin_us: oacfw's end spins first, then times out)
    res = run(remote(endpoint=ep, step_timeout_s=0.2, spin_us=spin_us,
                     params={"fault": "hang", "at": 4}))
    failed(res, 4, "'hold 1.0'", "no COMMAND within controller.step_timeout_s=0.2 s")


def test_a_client_that_never_answers_the_handshake_fails_the_setup_naming_the_endpoint(
        tmp_path):
    ep = raw_server(tmp_path, lambda *_: None)
    res = run(remote(endpoint=ep, handshake_timeout_s=0.2))
    err = failed(res, None, ep, "during the handshake", "no WELCOME within "
                 "controller.handshake_timeout_s=0.2 s")
    assert err.phase == "setup"


def test_a_client_of_another_protocol_version_is_refused_naming_both_versions(tmp_path):
    ep = raw_server(tmp_path, lambda *_: welcome(version=2))
    err = failed(run(remote(endpoint=ep)), None, "protocol version 2", "speaks version 1")
    assert err.type == "ProtocolError"


def _script(step_reply, k=0):
    """Answers HELLO and RESET (K = ``k``) correctly, STEPs with ``step_reply(step)``."""
    def answer(mtype, step, body):
        if mtype == MsgType.HELLO:
            return welcome()
        if mtype == MsgType.RESET:
            return message(MsgType.READY, 0, np.full(1, float(k)).tobytes())
        if mtype == MsgType.STEP:
            return step_reply(step)
        return message(MsgType.BYE)
    return answer


def command(step, n=18, qd=0.0):
    body = np.zeros(n)
    body[:7], body[7] = qd, 5
    return message(MsgType.COMMAND, step, body.astype("<f8").tobytes())


@pytest.mark.parametrize("bad, words", [
    (lambda k: command(k, n=17), ["COMMAND has a body of 136 bytes", "expected 144",
                                  "qd (7), diagnostics (11)"]),
    (lambda k: command(k, n=25), ["body of 200 bytes"]),
    (lambda k: message(MsgType.READY, k, np.zeros(1).tobytes()), ["a READY message where "
                                                                  "a COMMAND was due"]),
    (lambda k: message(42, k), ["a type 42 message"]),
    (lambda k: command(k + 1), ["answers step 4"]),
    (lambda k: command(k, qd=np.nan), ["qd is not finite"]),
])
def test_a_malformed_command_fails_the_run_at_its_step_saying_what_is_wrong(tmp_path, bad,
                                                                           words):
    ep = raw_server(tmp_path, _script(lambda k: bad(k) if k == 3 else command(k)))
    failed(run(remote(endpoint=ep)), 3, "'raw 0.1'", "at step 3", *words)


def diagnosed(step, **fields):
    """A COMMAND for K = 1 (18 + 11 floats): qd 0, status 5, one unused control point, with
    ``fields`` (names of the COMMAND's fields) set."""
    body = np.zeros(29)
    body[7], body[18], body[27] = 5, -1, -1  # status; cp_link, cp_obstacle: unused slot
    at = {"status": 7, "iterations": 8, "n_rows": 9, "n_rows_active": 10, "cp_link": 18,
          "cp_obstacle": 27}
    for name, value in fields.items():
        body[at[name]] = value
    return message(MsgType.COMMAND, step, body.astype("<f8").tobytes())


@pytest.mark.parametrize("bad, words", [
    ({"cp_link": 2.5}, ["its cp_link [2.5] / cp_obstacle [-1.0] are not integers"]),
    ({"cp_obstacle": np.nan}, ["cp_obstacle [nan] are not integers"]),
    ({"status": 7}, ["its status 7.0 is not an oacfw.types.SolveStatus (0-5)"]),
    ({"iterations": 1.5}, ["its iterations, n_rows, n_rows_active [1.5, 0.0, 0.0] must be"]),
    ({"n_rows": 1, "n_rows_active": 2}, ["n_rows_active <= n_rows"]),
])
def test_malformed_diagnostics_fail_the_run_at_their_step_naming_the_field(tmp_path, bad,
                                                                           words):
    ep = raw_server(tmp_path, _script(lambda k: diagnosed(k, **(bad if k == 3 else {})), k=1))
    failed(run(remote(endpoint=ep)), 3, "'raw 0.1'", "at step 3", *words)


def test_a_nan_from_a_python_session_and_its_exception_are_reported_with_the_step(tmp_path):
    res = run(remote(endpoint=served(tmp_path, Hold), params={"fault": "nan", "at": 9}))
    failed(res, 9, "qd is not finite: [0.0, 0.0, nan")
    res = run(remote(endpoint=served(tmp_path, Hold, "d.sock"),
                     params={"fault": "raise", "at": 2}))
    failed(res, 2, "reported an error: step 2 failed: RuntimeError: the law diverged")


def test_slow_steps_are_counted_against_the_control_period(tmp_path):
    slow = [5, 6, 20, 30, 41]
    res = run(remote(endpoint=served(tmp_path, Hold), params={"fault": "slow", "at": slow}))
    assert res.status == "completed"
    assert res.compute_time.over_budget_steps >= len(slow)
    assert res.compute_time.max_us >= 3000.0


def test_an_absent_endpoint_fails_at_once_saying_how_to_start_one(tmp_path):
    ep = f"unix://{tmp_path / 'nobody.sock'}"
    err = failed(run(remote(endpoint=ep)), None, f"no controller listens at {ep}",
                 "python -m oacfw.remote serve")
    assert err.type == "EndpointError"


def test_a_taken_endpoint_is_refused_by_the_server_and_by_oacfw_starting_a_client(tmp_path):
    ep = parse_endpoint(f"unix://{tmp_path / 'taken.sock'}")
    holder = listen(ep)
    try:
        with pytest.raises(EndpointError, match="is taken"):
            listen(ep)
        cmd = [sys.executable, "-m", "oacfw.remote", "serve", "--controller", "baseline"]
        failed(run(remote(endpoint=ep.text, command=cmd)), None, "is taken")
    finally:
        holder.close()
    port_holder = socket.socket()
    port_holder.bind(("127.0.0.1", 0))
    port_holder.listen(1)
    tcp = f"tcp://127.0.0.1:{port_holder.getsockname()[1]}"
    try:
        with pytest.raises(EndpointError, match="taken"):
            listen(parse_endpoint(tcp))
    finally:
        port_holder.close()


def test_a_started_client_is_stopped_by_its_pid_at_the_end(monkeypatch, tmp_path):
    monkeypatch.setenv("PYTHONPATH", str(TESTS))
    pid_file = tmp_path / "pid"
    cmd = [sys.executable, "-c", "import os, sys, runpy; open(sys.argv[1], 'w').write("
           "str(os.getpid())); sys.argv = ['x', 'serve', '--session', 'remote_clients:Hold'];"
           " runpy.run_module('oacfw.remote', run_name='__main__')", str(pid_file)]
    assert run(remote(command=cmd)).status == "completed"
    pid = int(pid_file.read_text())
    alive = subprocess.run(["ps", "-p", str(pid), "-o", "stat="], capture_output=True,
                           text=True).stdout.strip()
    assert alive in ("", "Z"), alive  # gone (or a zombie being reaped)


def test_the_schema_table_of_docs_remote_md_is_the_wire_modules_field_tables():
    from oacfw.remote.wire import schema_markdown

    text = (TESTS.parent / "docs" / "remote.md").read_text()
    start = "<!-- remote-schema: oacfw.remote.wire.schema_markdown() -->\n"
    table = text.split(start, 1)[1].split("<!-- /remote-schema -->", 1)[0]
    assert table == schema_markdown()


def test_the_constants_the_docs_state_are_the_protocols():
    from oacfw.remote.link import STOP_GRACE_S
    from oacfw.remote.wire import MsgType

    docs = (TESTS.parent / "docs" / "remote.md").read_text()
    readme = (TESTS.parent / "README.md").read_text()
    assert f"{HEADER_SIZE}-byte header" in docs and f"{HEADER_SIZE}-byte header" in readme
    assert f"protocol version (u16, now {PROTOCOL_VERSION})" in docs
    assert f"SIGKILL after {STOP_GRACE_S:g} s" in docs
    assert ", ".join(f"{t.name} {int(t)}" for t in MsgType) in docs.replace("\n", " ")


class Hold2(Hold):
    name = "hold2"


def test_remote_runs_are_labelled_on_the_board_by_their_client(tmp_path):
    from oacfw.reporting.runs import Run, variant_keys

    runs = [Run(tmp_path / c.name, run(remote(endpoint=served(tmp_path, c, f"{c.name}.sock"))))
            for c in (Hold, Hold2)]
    runs.append(Run(tmp_path / "b", run({"controller": {"name": "baseline"},
                                         "scenario": SHORT, "save_trace": False})))
    assert sorted(variant_keys(runs, "controller").values()) == [
        "baseline", "remote:hold", "remote:hold2"]


def test_a_session_over_loopback_tcp_runs_like_one_over_a_unix_socket(tmp_path):
    with socket.socket() as free:
        free.bind(("127.0.0.1", 0))
        port = free.getsockname()[1]
    ep = f"tcp://127.0.0.1:{port}"
    ready = threading.Event()
    threading.Thread(target=serve, args=(Hold, ep), daemon=True,
                     kwargs=dict(max_sessions=1, on_ready=lambda _: ready.set())).start()
    assert ready.wait(10)
    res = run(remote(endpoint=ep))
    assert res.status == "completed" and res.n_steps == 50
    assert res.controller.provenance["endpoint"] == ep


def test_serve_refuses_a_taken_endpoint_with_exit_code_2(tmp_path):
    ep = parse_endpoint(f"unix://{tmp_path / 'held.sock'}")
    holder = listen(ep)
    try:
        proc = subprocess.run([sys.executable, "-m", "oacfw.remote", "serve", "--session",
                               "remote_clients:Hold", "--endpoint", ep.text],
                              capture_output=True, text=True, timeout=120,
                              env={**os.environ, "PYTHONPATH": str(TESTS)})
    finally:
        holder.close()
    assert proc.returncode == 2
    assert f"endpoint {ep.text} is taken" in proc.stderr


def test_serve_suggests_the_controller_in_its_own_syntax_with_exit_code_2(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "oacfw.remote", "serve", "--controller",
                           "flaco", "--endpoint", f"unix://{tmp_path / 's.sock'}"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2
    assert "Did you mean 'flacco'? Use --controller flacco." in proc.stderr, proc.stderr
    assert "+controller" not in proc.stderr


def test_a_client_that_exits_before_listening_is_reported_with_its_output():
    cmd = [sys.executable, "-c", "import sys; print('no licence for the law'); sys.exit(4)"]
    failed(run(remote(command=cmd)), None, "it exited before listening", "code 4",
           "no licence for the law")


def assert_served_like_flacco(tmp_path, duration: float, **remote_params):
    """A DRDO run of ``duration`` [s] through the remote controller with ``remote_params``
    has Flacco's in-process commands and metrics, bit for bit; its result."""
    scenario = {"name": "drdo", "params": {"duration": duration}}
    here = run({"controller": {"name": "flacco"}, "scenario": scenario}, tmp_path / "here")
    there = run({"controller": {"name": "remote", "params": remote_params},
                 "scenario": scenario}, tmp_path / "there")
    assert here.status == there.status == "completed" and there.metrics == here.metrics
    a, b = RunData.load(tmp_path / "here").trace, RunData.load(tmp_path / "there").trace
    assert np.array_equal(a.qd_cmd, b.qd_cmd)
    return there


@pytest.mark.parametrize("oacfw_spin_us", [0.0, 300.0])
def test_a_spinning_server_answers_bit_for_bit_like_a_blocking_one(tmp_path, oacfw_spin_us):
    cmd = [sys.executable, "-m", "oacfw.remote", "serve", "--controller", "flacco",
           "--spin-us", "300"]
    assert_served_like_flacco(tmp_path, 0.6, command=cmd, spin_us=oacfw_spin_us)


def test_a_channel_polls_for_its_spin_then_leaves_the_wait_to_the_blocking_receive():
    from oacfw.remote.transport import Channel

    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    try:
        buf = bytearray(64)
        assert Channel(a, stream=False).poll(buf) is None  # no spin: at once
        t0 = time.perf_counter()
        assert Channel(a, stream=False, spin_s=0.02).poll(buf) is None  # nothing came
        assert time.perf_counter() - t0 >= 0.02
        b.send(b"hello")
        assert Channel(a, stream=False, spin_s=0.02).poll(buf) == 5 and buf[:5] == b"hello"
        b.send(b"again")
        assert Channel(a, stream=False, spin_s=0.02).recv(buf, 1.0) == (buf, 5)
    finally:
        a.close()
        b.close()


@pytest.mark.parametrize("spin", ["-1", "2e6", "nan"])
def test_serve_refuses_a_spin_out_of_range_with_exit_code_2(spin, tmp_path):
    proc = subprocess.run([sys.executable, "-m", "oacfw.remote", "serve", "--controller",
                           "flacco", "--spin-us", spin, "--endpoint",
                           f"unix://{tmp_path / 's.sock'}"], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2 and f"argument --spin-us: {spin} is invalid: expected a " \
        "finite number >= 0 and <= 1e+06" in proc.stderr, proc.stderr


def test_listing_the_plugins_imports_neither_the_link_nor_the_server():
    """Every command that lists the plugins imports the ``remote`` controller plugin; it
    needs only the protocol's errors and header then (the session's link and the Python
    SDK's server are imported when used), and ``from oacfw.remote import Session`` still
    works."""
    run_fresh("import warnings\n"
              "warnings.simplefilter('ignore')\n"
              "from oacfw.registry import default_registry\n"
              "assert 'remote' in default_registry().names('controller')\n"
              "heavy = loaded('oacfw.remote.link', 'oacfw.remote.server')\n"
              "assert not heavy, heavy\n"
              "from oacfw.remote import Session, serve\n"
              "assert Session.__module__ == 'oacfw.remote.server' and callable(serve)\n")


# --- shared memory ------------------------------------------------------------------------
def _regions() -> set[str]:
    return {p.name for p in Path("/dev/shm").glob("oacfw-remote-*")}


def test_flacco_over_shared_memory_is_bit_identical_and_leaves_no_region(tmp_path):
    """``controller.shared_memory=true``: the session's messages go through a region both
    processes map (the client lists the feature); the commands and metrics are the
    in-process ones bit for bit, and the region's file is gone when the run is."""
    before = _regions()
    cmd = [sys.executable, "-m", "oacfw.remote", "serve", "--controller", "flacco"]
    there = assert_served_like_flacco(tmp_path, 1.5, command=cmd, shared_memory=True)
    assert there.controller.provenance["features"] == ["shared_memory"]
    assert _regions() == before


def test_a_client_that_crashes_or_hangs_over_shared_memory_fails_the_run_at_its_step(
        monkeypatch, tmp_path):
    """Nothing travels on the socket while both ends spin on the region: its hang-up is how
    oacfw learns of a crash (within the spin's check interval, not at the step timeout);
    a hang is the step timeout's, as on the socket."""
    monkeypatch.setenv("PYTHONPATH", str(TESTS))
    before = _regions()
    cmd = [sys.executable, "-m", "oacfw.remote", "serve", "--session", "remote_clients:Hold"]
    res = run(remote(command=cmd, shared_memory=True, step_timeout_s=5.0,
                     params={"fault": "crash", "at": 7}))
    assert res.phase_times.episode_s < 2.0
    failed(res, 7, "'hold 1.0'", "at step 7", "closed the connection", "code 3")
    res = run(remote(command=cmd, shared_memory=True, step_timeout_s=0.2,
                     params={"fault": "hang", "at": 4}))
    failed(res, 4, "'hold 1.0'", "no COMMAND within controller.step_timeout_s=0.2 s")
    assert _regions() == before


def test_a_shared_memory_session_with_a_server_thread_of_the_same_process_is_refused(
        tmp_path):
    """Two spinning threads of one process take turns holding Python's GIL (a step took
    seconds): the server refuses the second channel of its process, naming it."""
    res = run(remote(endpoint=served(tmp_path, Hold), shared_memory=True))
    failed(res, None, "cannot be mapped", "already open in this process",
           "a process of its own")


def test_a_client_that_does_not_map_the_offered_shared_memory_fails_the_setup(tmp_path):
    """A client of an SDK without the feature answers WELCOME without it: the run fails
    in setup saying so (rather than a benchmark of another transport than asked for)."""
    before = _regions()

    def answer(mtype, step, body):
        return welcome() if mtype == MsgType.HELLO else None

    res = run(remote(endpoint=raw_server(tmp_path, answer), shared_memory=True))
    failed(res, None, "does not map the shared memory HELLO offered", "'shared_memory'")
    assert _regions() == before


def test_shared_memory_with_a_tcp_endpoint_is_a_parameter_error_naming_both():
    with pytest.raises(ParameterError) as exc:
        run(remote(endpoint="tcp://127.0.0.1:5999", shared_memory=True))
    text = str(exc.value)
    assert "controller.endpoint='tcp://127.0.0.1:5999', controller.shared_memory=True are " \
        "invalid together" in text and "Unix-socket" in text


def test_a_shared_memory_channel_cuts_a_longer_message_like_a_seqpacket_socket(
        tmp_path, monkeypatch):
    from oacfw.remote.shm import ShmChannel

    # both ends in this process, not spinning against each other: the one-per-process
    # guard is not what this tests
    monkeypatch.setattr(ShmChannel, "_claim", classmethod(lambda cls, oacfw: None))
    monkeypatch.setattr(ShmChannel, "_release", classmethod(lambda cls, oacfw: None))
    a, b = socket.socketpair(socket.AF_UNIX, socket.SOCK_SEQPACKET)
    ours = ShmChannel.create(a, capacity=64, directory=tmp_path)
    theirs = ShmChannel.attach(str(ours.path), 64, b)
    try:
        ours.send(b"hello")
        buf = bytearray(8)
        assert theirs.recv(buf, 1.0) == (buf, 5) and buf[:5] == b"hello"
        theirs.send(b"0123456789")
        assert ours.recv(buf, 1.0) == (buf, 8) and buf == b"01234567"  # cut: len(buf)
        with pytest.raises(ValueError, match="longer than the shared-memory channel's 64"):
            ours.send(bytes(65))
        t0 = time.perf_counter()
        with pytest.raises(TimeoutError):
            ours.recv(buf, 0.02)
        assert time.perf_counter() - t0 >= 0.02
        # a quiet wait spins 20 ms, then sleeps between its checks: the core is let go
        t0, cpu0 = time.perf_counter(), time.thread_time()
        with pytest.raises(TimeoutError):
            ours.recv(buf, 0.3)
        assert time.perf_counter() - t0 >= 0.3 and time.thread_time() - cpu0 < 0.15
        theirs.close()
        with pytest.raises(PeerClosedError):
            ours.recv(buf, 5.0)
    finally:
        ours.close()
        theirs.close()
