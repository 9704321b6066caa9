"""``fieldsim`` on bad input: one line on stderr, exit code 2, no traceback, no recording."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from missions.cli import USAGE_ERROR, main

FIELDSIM = Path(sys.executable).with_name("fieldsim")


def _bad(tmp_path: Path, capsys, *args: str) -> str:
    out = tmp_path / "run.rrd"
    argv = ["drive", "--duration", "1", "--quiet", "--out", str(out), *args]
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors exit
        rc = exc.code
    cap = capsys.readouterr()
    assert rc == USAGE_ERROR
    err = cap.err.strip()
    assert len(err.splitlines()) == 1, err
    assert "Traceback" not in err and cap.out == ""
    # Nothing that could pass for a run, not even a partial file.
    assert not any(p.suffix in (".rrd", ".partial") for p in tmp_path.rglob("*"))
    return err


def test_unknown_robot(tmp_path, capsys) -> None:
    err = _bad(tmp_path, capsys, "--robot", "wall-e")
    assert "unknown robot 'wall-e'" in err and "anymal, husky, spot" in err


def test_unknown_world_lists_the_worlds(tmp_path, capsys) -> None:
    err = _bad(tmp_path, capsys, "--world", "mars")
    assert "unknown world 'mars'" in err
    for name in ("flat", "lunar", "desert", "steps_10cm"):
        assert name in err


@pytest.mark.parametrize("value", ["-1", "0", "inf", "nan", "soon"])
def test_bad_duration(tmp_path, capsys, value: str) -> None:
    err = _bad(tmp_path, capsys, f"--duration={value}")
    assert "--duration" in err


def test_missing_terrain_file(tmp_path, capsys) -> None:
    err = _bad(tmp_path, capsys, "--world", str(tmp_path / "nope.npz"))
    assert "nope.npz" in err and "no such terrain file" in err


@pytest.mark.parametrize("suffix,content", [(".npz", b"not a zip"), (".obj", b"v 1 2\nf 1 2 3\n")])
def test_corrupt_terrain_file(tmp_path, capsys, suffix: str, content: bytes) -> None:
    sub = tmp_path / "in"
    sub.mkdir()
    bad = sub / f"broken{suffix}"
    bad.write_bytes(content)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    err = _bad(out_dir, capsys, "--world", str(bad))
    assert "broken" in err and "not a readable" in err


def test_wrong_array_in_terrain_file(tmp_path, capsys) -> None:
    sub = tmp_path / "in"
    sub.mkdir()
    bad = sub / "flat1d.npz"
    np.savez(bad, heights=np.zeros(5), resolution=0.1)
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    err = _bad(out_dir, capsys, "--world", str(bad))
    assert "flat1d.npz" in err


@pytest.mark.parametrize(
    "start,needle",
    [
        ("1,2", "expected 'x,y,yaw'"),
        ("a,b,c", "expected 'x,y,yaw'"),
        ("nan,0,0", "expected"),
        ("100,0,0", "outside the world 'flat'"),
    ],
)
def test_bad_start(tmp_path, capsys, start: str, needle: str) -> None:
    err = _bad(tmp_path, capsys, f"--start={start}")
    assert "--start" in err and needle in err


@pytest.mark.parametrize("schedule", ["0:1,2", "garbage", "0:1,0,0; x:1,0,0", "-1:1,0,0", ";"])
def test_bad_schedule(tmp_path, capsys, schedule: str) -> None:
    err = _bad(tmp_path, capsys, f"--schedule={schedule}")
    assert "--schedule" in err and "t:vx,vy,wz" in err


def test_unknown_option_is_one_line(tmp_path, capsys) -> None:
    err = _bad(tmp_path, capsys, "--speed", "3")
    assert "unrecognized arguments: --speed 3" in err


def test_bench_rejects_unknown_robot(capsys) -> None:
    assert main(["bench", "locomotion", "--robots", "spot,r2d2"]) == USAGE_ERROR
    assert "unknown robot 'r2d2'" in capsys.readouterr().err


def test_console_script_bad_input(tmp_path) -> None:
    out = tmp_path / "run.rrd"
    proc = subprocess.run(
        [str(FIELDSIM), "drive", "--robot", "spot", "--world", "atlantis", "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == USAGE_ERROR
    assert len(proc.stderr.strip().splitlines()) == 1
    assert "unknown world 'atlantis'" in proc.stderr
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    assert not out.exists()


def test_drive_with_a_schedule_succeeds(tmp_path, capsys) -> None:
    out = tmp_path / "sched.rrd"
    rc = main(
        [
            "drive",
            "--robot",
            "husky",
            "--world",
            "flat",
            "--duration",
            "2",
            "--quiet",
            "--schedule",
            "0:0.5,0,0; 1:0.5,0,0.5",
            "--out",
            str(out),
        ]
    )
    assert rc == 0 and out.exists() and out.stat().st_size > 0
    assert not out.with_name(out.name + ".partial").exists()
    summary = json.loads(capsys.readouterr().out)
    assert summary["robot"] == "husky" and summary["fell_at"] is None
    # 1 s straight at up to 0.5 m/s, then 1 s arcing: it went somewhere, not too far.
    assert 0.3 < summary["distance_m"] < 1.1


def test_explore_writes_the_coverage_and_the_loop_split(tmp_path, capsys) -> None:
    # A short exploration in physics: the summary carries the figures the perception issue
    # names (coverage curve, t95, sweep bound, timing split) and the robots map something.
    out = tmp_path / "ex"
    rc = main(["explore", "--robots", "spot,anymal", "--duration", "30", "--out", str(out),
               "--no-record", "--quiet"])
    assert rc == 0
    s = json.loads((out / "summary.json").read_text())
    cov = s["coverage"]
    assert cov["area_m2"] > 2000 and cov["sweep_bound_s"] > 0 and "t95_s" in cov
    assert cov["curve"][-1][1] > 0.02  # 30 s of two robots walking map a few percent
    assert all(cov["curve"][i][1] <= cov["curve"][i + 1][1] for i in range(len(cov["curve"]) - 1))
    split = s["timing"]
    for key in ("physics", "control", "sensing", "mapping", "planning", "recording"):
        assert 0.0 <= split[key] <= 1.0
    assert sum(split.values()) == pytest.approx(1.0, abs=0.05)
    assert set(s["robots"]) == {"spot", "anymal"}


def test_explore_rejects_an_unknown_robot(tmp_path, capsys) -> None:
    rc = main(["explore", "--robots", "spot,wall-e", "--duration", "5", "--out", str(tmp_path / "x")])
    err = capsys.readouterr().err.strip()
    assert rc == USAGE_ERROR and "--robots" in err and "wall-e" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "x").exists()
