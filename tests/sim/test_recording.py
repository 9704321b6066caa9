"""The Rerun recording of ``fieldsim drive`` opens and holds what the viewer shows."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from missions.cli import main
from robots.registry import load

RERUN = Path(sys.executable).with_name("rerun")


def _drive(tmp_path: Path, capsys, robot: str, *extra: str) -> tuple[Path, dict]:
    out = tmp_path / f"{robot}.rrd"
    rc = main(
        [
            "drive",
            "--robot",
            robot,
            "--world",
            "flat",
            "--duration",
            "2",
            "--quiet",
            "--out",
            str(out),
            *extra,
        ]
    )
    assert rc == 0
    return out, json.loads(capsys.readouterr().out)


def _chunks(path: Path) -> dict[str, list]:
    by_entity: dict[str, list] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        by_entity.setdefault(str(chunk.entity_path), []).append(chunk)
    return by_entity


def _scalars(chunks: list) -> tuple[np.ndarray, np.ndarray]:
    times, values = [], []
    for c in chunks:
        rb = c.to_record_batch()
        # The duration timeline reads back as timedeltas.
        times.extend(d.total_seconds() for d in rb.column("sim_time").to_pylist())
        values.extend(v[0] for v in rb.column("Scalars:scalars").to_pylist())
    order = np.argsort(times)
    return np.asarray(times)[order], np.asarray(values)[order]


@pytest.mark.parametrize("robot", ["spot", "husky"])
def test_recording_holds_terrain_bodies_and_velocities(tmp_path, capsys, robot: str) -> None:
    path, summary = _drive(tmp_path, capsys, robot, "--vx", "0.4")
    assert summary["recording"] == str(path) and summary["fell_at"] is None
    assert not path.with_name(path.name + ".partial").exists()
    ents = _chunks(path)
    assert "/world/terrain" in ents
    assert all(c.is_static for c in ents["/world/terrain"])
    # Every body of the robot has a pose track under world/robots/<robot>/<body>.
    spec = load(robot).build_spec()
    bodies = [b.name for b in spec.bodies if b.name and b.name != "world"]
    assert "base" in bodies
    for b in bodies:
        key = f"/world/robots/{robot}/{b.replace('/', '_')}"
        assert key in ents, (key, sorted(e for e in ents if "/robots/" in e)[:10])
        assert sum(c.num_rows for c in ents[key] if not c.is_static) >= 20
    for comp in ("vx", "vy", "wz"):
        for kind in ("commanded", "actual"):
            assert f"/velocity/{robot}/{comp}/{kind}" in ents
    t, vx_cmd = _scalars(ents[f"/velocity/{robot}/vx/commanded"])
    assert len(t) == 20 and np.all(vx_cmd == 0.4)
    _, vx_act = _scalars(ents[f"/velocity/{robot}/vx/actual"])
    assert vx_act[-1] == pytest.approx(0.4, abs=0.15)


def test_recording_of_a_schedule(tmp_path, capsys) -> None:
    path, summary = _drive(tmp_path, capsys, "anymal", "--schedule", "0:0.3,0,0; 1:0,0,0.4")
    sim_s, wz = _scalars(_chunks(path)["/velocity/anymal/wz/commanded"])
    assert sim_s[0] == 0.0 and sim_s[-1] == pytest.approx(1.9)
    assert np.all(wz[sim_s < 1.0 - 1e-6] == 0.0)
    assert np.all(wz[sim_s >= 1.0 - 1e-6] == 0.4)
    assert summary["distance_m"] > 0.1


def test_rerun_verify_passes(tmp_path, capsys) -> None:
    path, _ = _drive(tmp_path, capsys, "spot")
    proc = subprocess.run(
        [str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stdout + proc.stderr


def test_map_frame_puts_north_up_one_pixel_per_cell() -> None:
    from sim.recorder import MapFrame, colorize

    f = MapFrame((-1.0, 2.0), 0.5, (4, 6))  # 3 m x 2 m
    px = f.px(np.array([[-1.0, 2.0], [2.0, 4.0], [0.0, 3.0]]))
    # The grid's lower-left corner is the image's bottom-left, its top-right the top-right.
    assert px.tolist() == [[0.0, 4.0], [6.0, 0.0], [2.0, 2.0]]
    grid = np.arange(24).reshape(4, 6)
    assert f.image(grid)[0].tolist() == grid[-1].tolist()  # image row 0 = northmost cells
    rgb = colorize(np.array([0.0, 1.0, np.nan]), "viridis", 0.0, 1.0, nan_color=(1, 2, 3))
    assert rgb.dtype == np.uint8 and rgb[2].tolist() == [1, 2, 3] and rgb[0].tolist() != rgb[1].tolist()

