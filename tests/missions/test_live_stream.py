"""Live recording (issue 15, item 6): ``fieldsim run --connect URL`` streams the mission to a
Rerun viewer or server while it runs, besides the file. The receiver here is Rerun's own
headless server (``rerun --port P --save live.rrd``), which writes what it receives as it
arrives; a viewer on a laptop would show the same stream."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from rerun.chunk import RrdReader

from missions.cli import main
from missions.runner import RunOptions, run_scenario
from missions.scenario import load_scenario

RERUN = Path(sys.executable).with_name("rerun")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _wait_listening(port: int, proc: subprocess.Popen, wait_s: float = 20.0) -> None:
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        assert proc.poll() is None, "the Rerun server exited"
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.5):
                return
        except OSError:
            time.sleep(0.2)
    raise AssertionError(f"no Rerun server on port {port}")


@pytest.fixture
def receiver(tmp_path):
    port = _free_port()
    live = tmp_path / "live.rrd"
    # Its own process group: the `rerun` script starts the real binary as a child, and
    # stopping only the script would leave the server running.
    proc = subprocess.Popen([str(RERUN), "--port", str(port), "--save", str(live)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    try:
        _wait_listening(port, proc)
        yield f"rerun+http://127.0.0.1:{port}/proxy", live
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=10)


@pytest.mark.filterwarnings("ignore:RRD file has no footer")
def test_the_mission_streams_live_while_it_runs(receiver, tmp_path) -> None:
    url, live = receiver
    sizes: list[int] = []
    running = threading.Event()
    running.set()

    def watch() -> None:
        # The live file's size seen while the mission is still running.
        while running.is_set():
            sizes.append(live.stat().st_size if live.exists() else 0)
            time.sleep(0.5)

    th = threading.Thread(target=watch, daemon=True)
    th.start()
    try:
        run_scenario(load_scenario("esric", []),
                     RunOptions(duration_s=40.0, out_dir=tmp_path / "run", connect=url))
    finally:
        running.clear()
        th.join()
    assert max(sizes) > 0, "nothing arrived at the viewer before the mission ended"
    assert (tmp_path / "run" / "recording.rrd").is_file(), "the file is written as well"
    time.sleep(1.0)
    paths = {str(c.entity_path) for c in RrdReader(str(live)).stream().to_chunks()}
    for p in ("/world/terrain", "/metrics/coverage", "/maps/team/coverage", "/maps/mc/elevation"):
        assert p in paths, p
    assert any(p.startswith("/world/robots/spot/") for p in paths)


def test_a_malformed_address_is_one_line_and_exit_2(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(["run", "esric", "--duration", "5", "--out", str(tmp_path / "x"),
              "--connect", "http://localhost:9876"])
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--connect" in err[0] and "rerun+http://" in err[0]
    assert not (tmp_path / "x").exists(), "nothing written for a user mistake"
