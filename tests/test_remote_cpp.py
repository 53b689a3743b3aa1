"""The C++ SDK: its example law (sdk/cpp/examples/dls_damper), built with CMake, runs an
episode through the remote protocol and agrees with its Python statement step by step;
the conformance checks pass through the wire; the C++ side refuses another protocol."""

from __future__ import annotations

import json
import resource
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from oacfw.cli.plugins import main as plugins_main
from oacfw.registry import Registry
from oacfw.remote.server import Command, _step_input, step_views
from oacfw.remote.wire import HEADER_SIZE, MsgType, message, parse_header
from oacfw.runner import run
from oacfw.trace import RunData
from oacfw_plugins.controllers.remote import Remote

SDK = Path(__file__).parents[1] / "sdk" / "cpp"
sys.path.insert(0, str(SDK / "examples" / "dls_damper"))
from dls_damper import DlsDamper  # noqa: E402


@pytest.fixture(scope="module")
def binary(tmp_path_factory) -> Path:
    """The example built with CMake (skipped when the compiler or the libraries are
    missing: `apt-get install g++ cmake libeigen3-dev nlohmann-json3-dev`)."""
    for tool in ("cmake", "g++"):
        if shutil.which(tool) is None:
            pytest.skip(f"{tool} is not installed")
    build = tmp_path_factory.mktemp("cpp-build")
    conf = subprocess.run(["cmake", "-S", str(SDK), "-B", str(build),
                           "-DCMAKE_BUILD_TYPE=Release"], capture_output=True, text=True)
    if conf.returncode != 0:  # a missing library: Eigen3 or nlohmann_json not found
        pytest.skip("CMake cannot configure the C++ SDK (Debian: libeigen3-dev, "
                    f"nlohmann-json3-dev): {conf.stderr.strip().splitlines()[-1:]}")
    made = subprocess.run(["cmake", "--build", str(build)], capture_output=True, text=True)
    assert made.returncode == 0, made.stdout[-3000:] + made.stderr[-3000:]
    return build / "dls_damper"


class Lockstep(Remote):
    """The remote controller, also handing every STEP it sends to the Python law."""

    name = "lockstep"
    diffs: list[float] = []
    active: list[bool] = []

    def reset(self, state, obstacles):
        super().reset(state, obstacles)
        self.twin, self.out = DlsDamper(dict(self.params.params), self.dt), Command(1)
        self.twin.reset(state, obstacles)
        self.sent = step_views(self.link.step_frame.buf, obstacles.count, True)

    def step(self, state, obstacles, reference):
        got = super().step(state, obstacles, reference)
        self.out.clear()
        self.twin.step(_step_input(self.sent, self._n - 1, True), self.out)
        self.diffs.append(float(np.max(np.abs(got.qd - self.out.qd))))
        cp = got.diagnostics.control_points
        assert np.array_equal(cp.active, self.out.cp_active != 0)
        assert np.allclose(cp.magnitude, self.out.cp_magnitude, rtol=0, atol=1e-12)
        self.active.append(bool(cp.active[0]))
        return got


@pytest.mark.slow
def test_the_cpp_law_matches_its_python_statement_to_1e12_over_a_drdo_episode(binary):
    reg = Registry()
    reg.load_entry_points()
    reg.register("controller", Lockstep)
    res = run({"controller": {"name": "lockstep", "params": {"command": [str(binary)]}},
               "scenario": {"name": "drdo"}, "save_trace": False}, registry=reg)
    assert res.status == "completed", res.error
    assert len(Lockstep.diffs) == res.n_steps == 10_000
    assert max(Lockstep.diffs) <= 1e-12
    assert sum(Lockstep.active) > 100  # the damper acted: the comparison covers it
    assert res.controller.provenance["client_name"] == "dls_damper_cpp"
    assert res.metrics["min_clearance"] > 0.0


def test_the_cpp_law_passes_the_conformance_checks_through_the_wire(binary, capsys):
    assert plugins_main(["check", "remote", "-p", f"command={binary}"]) == 0
    out = capsys.readouterr().out
    assert "determinism" in out and "main_task" in out and "eq2_bounds" in out


def test_the_cpp_sdk_answers_another_protocol_version_with_an_error_naming_its_own(
        binary, tmp_path):
    path = tmp_path / "cpp.sock"
    server = subprocess.Popen([str(binary), f"unix://{path}"], stderr=subprocess.PIPE)
    try:
        assert b"listening" in server.stderr.readline()
        with socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET) as s:
            s.connect(str(path))
            s.send(message(MsgType.HELLO, 0, json.dumps({"dt": 1e-3}).encode(), version=2))
            reply = s.recv(4096)
        h = parse_header(reply)
        assert h.mtype == MsgType.ERROR
        assert b"speaks protocol version 1; oacfw sent version 2" in reply[HEADER_SIZE:]
    finally:
        server.terminate()
        server.wait(5)


def test_a_spinning_cpp_client_answers_bit_for_bit_like_a_blocking_one(binary, tmp_path,
                                                                       monkeypatch):
    scenario = {"name": "drdo", "params": {"duration": 1.0}}
    res, cpu = {}, {}
    for spin in ("0", "1000"):
        monkeypatch.setenv("OACFW_REMOTE_SPIN_US", spin)  # the client inherits it
        params = {"command": [str(binary)], "spin_us": float(spin)}  # both ends spin
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        res[spin] = run({"controller": {"name": "remote", "params": params},
                         "scenario": scenario}, tmp_path / spin)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)  # the client, reaped at the end
        cpu[spin] = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
        assert res[spin].status == "completed", res[spin].error
    # the client spun: it used the CPU between the steps (tens of microseconds of each of
    # the 1000 at least) that it leaves idle when it blocks
    assert cpu["1000"] - cpu["0"] > 0.03, cpu
    assert res["0"].metrics == res["1000"].metrics
    a, b = (RunData.load(tmp_path / s).trace for s in ("0", "1000"))
    assert np.array_equal(a.qd_cmd, b.qd_cmd) and np.array_equal(a.q, b.q)


def test_the_cpp_client_over_shared_memory_answers_bit_for_bit_like_over_the_socket(
        binary, tmp_path):
    """The C++ SDK maps the region HELLO offers (release stores, acquire loads against the
    Python end's ordered ones) and lists the feature; a crash of it is seen through the
    silent socket's hang-up (tests/test_remote.py covers that for both SDKs' protocol)."""
    scenario = {"name": "drdo", "params": {"duration": 1.0}}
    res = {}
    for shm in (False, True):
        params = {"command": [str(binary)], "shared_memory": shm}
        res[shm] = run({"controller": {"name": "remote", "params": params},
                        "scenario": scenario}, tmp_path / str(shm))
        assert res[shm].status == "completed", res[shm].error
    assert res[True].controller.provenance["features"] == ["kinematics", "shared_memory"]
    assert res[False].metrics == res[True].metrics
    a, b = (RunData.load(tmp_path / str(s)).trace for s in (False, True))
    assert np.array_equal(a.qd_cmd, b.qd_cmd) and np.array_equal(a.q, b.q)


@pytest.mark.parametrize("spin", ["-5", "1e7", "fast"])
def test_the_cpp_sdk_refuses_a_spin_out_of_range_with_exit_code_2(binary, tmp_path, spin):
    proc = subprocess.run([str(binary), f"unix://{tmp_path / 'c.sock'}"], capture_output=True,
                          text=True, timeout=30, env={"OACFW_REMOTE_SPIN_US": spin})
    assert proc.returncode == 2
    assert f"OACFW_REMOTE_SPIN_US={spin}: expected 0 to 1000000 [us]" in proc.stderr
