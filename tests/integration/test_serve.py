"""``reelpick serve`` as a real uvicorn server in a subprocess on a free loopback port."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request

import pytest

from tests.integration.daemon_proc import Daemon

pytestmark = pytest.mark.integration
TOKEN = "integration-token"


def _wait_finished(d: Daemon, pick_id: str, timeout: float = 120.0) -> dict:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        code, rec = d.call("GET", f"/api/v1/picks/{pick_id}", auth=False)
        assert code == 200
        if rec["status"] not in ("queued", "running"):
            return rec
        time.sleep(0.1)
    raise AssertionError(f"pick {pick_id} did not finish")


@pytest.fixture
def daemon(tmp_path):
    d = Daemon(["--sim", "--data-dir", str(tmp_path), "--time-scale", "0"], TOKEN).wait_ready()
    yield d
    d.stop()


def test_pick_over_http_with_the_client_command(daemon, tmp_path):
    code, body = daemon.call("POST", "/api/v1/picks", {"reel": "paper", "pile": 1}, auth=False)
    assert code == 401
    env = {**os.environ, "REELPICK_TOKEN": TOKEN}
    out = subprocess.run([sys.executable, "-m", "cell.cli", "pick", "paper", "--pile", "1", "--url", daemon.url],
                         env=env, capture_output=True, text=True, timeout=180)
    lines = out.stdout.splitlines()
    pick_id = lines[0].split()[1]
    rec = _wait_finished(daemon, pick_id)
    # the simulated pick's outcome is the cycle's business; the client reports it faithfully
    assert rec["status"] in ("succeeded", "failed"), rec
    assert out.returncode == (0 if rec["status"] == "succeeded" else 1), out.stdout + out.stderr
    assert lines[-1].startswith(f"pick {pick_id} {rec['status']}")
    assert [ln.strip() for ln in lines[1:-1]] == [s["name"] for s in rec["states"]]
    assert [s["name"] for s in rec["states"]][:3] == ["docking", "framing", "locating"]
    assert rec["estimates"] and all("method" in e for e in rec["estimates"])
    with urllib.request.urlopen(f"{daemon.url}/api/v1/picks/{pick_id}/image", timeout=10) as resp:
        assert resp.headers["Content-Type"] == "image/png" and resp.read(4) == b"\x89PNG"
    metrics = urllib.request.urlopen(f"{daemon.url}/metrics", timeout=10).read().decode()
    assert f'reelpick_picks_total{{outcome="{rec["status"]}"}} 1' in metrics
    code, st = daemon.call("GET", "/api/v1/status", auth=False)
    assert code == 200 and st["busy"] is False and st["devices"]["arm"]["motions"] > 0
    # the client's own failure path: a refused pick exits 1 with the daemon's message
    bad = subprocess.run([sys.executable, "-m", "cell.cli", "pick", "paper", "--pile", "99", "--url", daemon.url],
                         env=env, capture_output=True, text=True, timeout=60)
    assert bad.returncode == 1 and "422" in bad.stderr
    # logs are JSON lines on stdout
    daemon.stop()
    docs = [json.loads(line) for line in daemon.stdout if line.strip()]
    assert any(d["msg"].startswith(f"pick {pick_id} {rec['status']}") for d in docs)
    assert all({"ts", "level", "logger", "msg"} <= set(d) for d in docs)


def test_stop_signal_to_the_group_stops_cleanly(tmp_path):
    args = ["--sim", "--data-dir", str(tmp_path), "--time-scale", "0.1"]
    d = Daemon(args, TOKEN).wait_ready()
    assert d.terminate_group() == 0  # idle: a clean stop, no reset needed after it
    d = Daemon(args, TOKEN).wait_ready()
    try:
        assert d.call("GET", "/api/v1/status")[1]["needs_reset"] is False
        code, body = d.call("POST", "/api/v1/picks", {"reel": "paper", "pile": 1})
        assert code == 202
        time.sleep(1.0)
        assert d.terminate_group() == 0  # mid-pick: the pick is aborted (safe stop), then a clean stop
    finally:
        d.stop()
    d = Daemon(args, TOKEN).wait_ready()
    try:
        rec = d.call("GET", f"/api/v1/picks/{body['id']}")[1]
        assert rec["status"] == "aborted"
        st = d.call("GET", "/api/v1/status")[1]
        assert st["needs_reset"] is True and "aborted" in st["last_error"]
    finally:
        d.stop()


def test_refuses_to_start_without_a_token_unless_sim(tmp_path):
    cfg = tmp_path / "cell.yaml"
    cfg.write_text("{}\n")
    env = {k: v for k, v in os.environ.items() if k != "REELPICK_TOKEN"}
    out = subprocess.run([sys.executable, "-m", "cell.cli", "serve", "--config", str(cfg), "--data-dir",
                          str(tmp_path / "var")], env=env, capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "REELPICK_TOKEN" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "var").exists()  # refused before touching anything


def test_sim_without_token_prints_a_demo_token_that_works(tmp_path):
    d = Daemon(["--sim", "--data-dir", str(tmp_path), "--time-scale", "0"], None).wait_ready()
    try:
        line = next(line for line in d.stderr if line.startswith("demo token: "))
        d.token = line.split(": ", 1)[1].strip()
        assert len(d.token) >= 24
        assert d.call("POST", "/api/v1/abort")[0] == 200
        d.token = "wrong"
        assert d.call("POST", "/api/v1/reset")[0] == 401
    finally:
        d.stop()


def test_bad_requests_over_http_leave_a_running_pick_alone(tmp_path):
    # motions at a tenth of their real duration: the pick outlasts the bad requests
    daemon = Daemon(["--sim", "--data-dir", str(tmp_path), "--time-scale", "0.1"], TOKEN).wait_ready()
    try:
        _bad_requests_during_a_pick(daemon)
    finally:
        daemon.stop()


def _bad_requests_during_a_pick(daemon: Daemon) -> None:
    code, body = daemon.call("POST", "/api/v1/picks", {"reel": "paper", "pile": 1})
    assert code == 202
    pick_id = body["id"]

    def raw(method, path, data=b"", headers=None):
        req = urllib.request.Request(daemon.url + path, data=data or None, method=method,
                                     headers={"Authorization": f"Bearer {TOKEN}", **(headers or {})})
        try:
            with urllib.request.urlopen(req, timeout=10) as resp:
                return resp.status, json.loads(resp.read())
        except urllib.error.HTTPError as exc:
            return exc.code, json.loads(exc.read())

    def declared_too_large():
        # only the head, declaring a 1 MB body: the server answers 413 and closes without reading it (a
        # client writing the body meanwhile may get a broken pipe instead of the answer)
        with socket.create_connection(("127.0.0.1", daemon.port), timeout=10) as s:
            s.sendall(b"POST /api/v1/picks HTTP/1.1\r\nHost: 127.0.0.1\r\nAuthorization: Bearer " + TOKEN.encode()
                      + b"\r\nContent-Type: application/json\r\nContent-Length: 1000000\r\n\r\n")
            data = b""
            while chunk := s.recv(65536):
                data += chunk
        head, _, body = data.partition(b"\r\n\r\n")
        return int(head.split()[1]), json.loads(body)

    json_type = {"Content-Type": "application/json"}
    cases = [
        (raw("POST", "/api/v1/picks", b'{"reel": "paper", "pile": 1}', json_type), 409),
        (declared_too_large(), 413),
        (raw("POST", "/api/v1/picks", b'{"reel": "paper", "pile": "one"}', json_type), 422),
        (raw("POST", "/api/v1/picks", b'{"reel": "paper"', json_type), 422),
        (raw("POST", "/api/v1/picks", b'{"reel": "paper", "pile": 1}', {**json_type, "Authorization": "Bearer x"}), 401),
        (raw("GET", "/api/v1/unknown"), 404),
        (raw("PUT", "/api/v1/status"), 405),
    ]
    for (code, body), expected in cases:
        assert code == expected and isinstance(body["detail"], str), (expected, code, body)
    st = daemon.call("GET", "/api/v1/status")[1]
    assert st["busy"] is True and st["current_pick"] == pick_id and st["needs_reset"] is False
    n_states = len(daemon.call("GET", f"/api/v1/picks/{pick_id}")[1]["states"])
    rec = _wait_finished(daemon, pick_id)
    # it ran to its own end: not aborted, and its states went on after the bad requests
    assert rec["status"] in ("succeeded", "failed"), rec
    assert len(rec["states"]) > n_states and "abort" not in (rec["reason"] or "")


def _cell_process_pid(parent: int) -> int:
    """The pid of the daemon's cell process (its spawned child that is not the resource tracker)."""
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
            with open(f"/proc/{entry}/cmdline", "rb") as f:
                cmd = f.read().replace(b"\0", b" ")
        except OSError:
            continue
        if ppid == parent and b"spawn_main" in cmd and b"resource_tracker" not in cmd:
            return int(entry)
    raise AssertionError("no cell process")


def test_death_of_the_cell_process_stops_the_daemon_and_needs_reset(tmp_path):
    d = Daemon(["--sim", "--data-dir", str(tmp_path), "--time-scale", "0"], TOKEN).wait_ready()
    try:
        os.kill(_cell_process_pid(d.proc.pid), 9)
        assert d.proc.wait(60) == 1  # it stops by itself so that the service manager restarts it
    finally:
        d.stop()
    d2 = Daemon(["--sim", "--data-dir", str(tmp_path), "--time-scale", "0"], TOKEN).wait_ready()
    try:
        st = d2.call("GET", "/api/v1/status")[1]
        assert st["needs_reset"] is True and "did not shut down cleanly" in st["last_error"]
    finally:
        d2.stop()
