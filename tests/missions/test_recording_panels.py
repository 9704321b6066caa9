"""The mission recording a field engineer reads (issue 15): a 300 s ESRIC recording, read
back with Rerun's own reader (``rerun.chunk.RrdReader``), holds every listed entity, the
task kinds' annotation context and the mission layout; ``rerun rrd verify`` passes."""

from __future__ import annotations

import json
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from rerun.chunk import RrdReader

from autonomy.tasks import kind_color, kind_index, kind_names
from missions.recording import DONE, entities, task_classes
from missions.runner import RunOptions, run_scenario
from missions.scenario import load_scenario

RERUN = Path(sys.executable).with_name("rerun")
ROBOTS = ["spot", "anymal", "husky"]


@pytest.fixture(scope="module")
def esric300(tmp_path_factory) -> tuple[Path, dict]:
    out = tmp_path_factory.mktemp("esric300")
    summary = run_scenario(load_scenario("esric", []), RunOptions(duration_s=300.0, out_dir=out))
    return out / "recording.rrd", summary


@pytest.fixture(scope="module")
def chunks(esric300) -> dict[str, list]:
    by: dict[str, list] = {}
    for c in RrdReader(esric300[0]).stream().to_chunks():
        by.setdefault(str(c.entity_path), []).append(c)
    return by


def _has(ents: dict, path: str) -> bool:
    return path in ents or any(e.startswith(path + "/") for e in ents)


def test_every_listed_entity_exists(chunks) -> None:
    missing = [p for p in entities(ROBOTS) if not _has(chunks, p)]
    assert not missing, missing
    # What a 300 s ESRIC mission already holds: context images with their verdicts, ground
    # samples and the deposit measured from them, per-task entities of several kinds.
    for p in ("/images/context", "/images/context/caption", "/images/verdicts",
              "/maps/science/samples", "/maps/science/deposit"):
        assert _has(chunks, p), p
    kinds = {e.split("/")[3] for e in chunks if e.startswith("/world/tasks/")}
    assert {"exploration", "rock_candidate", "ground_analysis"} <= kinds
    # The hidden truth is static, in its own entity (toggleable); the maps change over time.
    assert all(c.is_static for c in chunks["/maps/science/truth"])
    for r in ROBOTS:
        rows = sum(c.num_rows for c in chunks[f"/maps/{r}/elevation"])
        assert rows >= 3, (r, rows)  # at 1 s, every 120 s, and at the end


def test_maps_are_pngs_of_the_map_grid(chunks) -> None:
    rb = chunks["/maps/spot/traversability"][-1].to_record_batch()
    blob = rb.column("EncodedImage:blob").to_pylist()[-1][0]
    data = bytes(blob)
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    w, h = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    assert (w, h) == (260, 260)  # ESRIC: 52 m at 0.2 m, one pixel per cell


def test_annotation_context_holds_the_task_kinds(chunks) -> None:
    rb = chunks["/"][0].to_record_batch()
    (ctx,) = rb.column("AnnotationContext:context").to_pylist()[0]  # one row, one context
    by_id = {c["class_id"]: c["class_description"]["info"] for c in ctx}
    for k in kind_names():
        assert by_id[kind_index(k)]["label"] == k
        r, g, b = kind_color(k)
        assert by_id[kind_index(k)]["color"] == (r << 24) | (g << 16) | (b << 8) | 0xFF
        assert by_id[kind_index(k) + DONE]["label"].startswith(k)
    assert len(by_id) == len(task_classes())


def _blueprint_names(path: Path) -> set[str]:
    r = RrdReader(path)
    (bp,) = r.blueprints()
    names = set()
    for c in r.stream(store=bp).to_chunks():
        rb = c.to_record_batch()
        for col in rb.schema.names:
            if col.endswith(":display_name"):
                names.update(v[0] for v in rb.column(col).to_pylist() if v)
    return names


def test_blueprint_is_the_mission_layout(esric300) -> None:
    names = _blueprint_names(esric300[0])
    want = {"world", "team map: who mapped each cell first", "coverage", "battery", "health",
            "selection optimality", "context image (as received)", "rock close-up",
            "operators' verdicts", "claims, conflicts, operators, faults"}
    want |= {f"{r}: own elevation and traversability" for r in ROBOTS}
    want |= {f"{r}: candidates by utility (Fig. 3)" for r in ROBOTS}
    want |= {f"{r}: onboard camera" for r in ROBOTS}
    want.add("mission control: the team's map as its link delivered it")
    assert want <= names, want - names


def test_recording_costs_little_and_verifies(esric300) -> None:
    path, summary = esric300
    assert summary["timing"]["recording"] < 0.10
    # ~25 kB per sim second at 300 s (static terrain and geometry included).
    assert path.stat().st_size < 8e6, path.stat().st_size
    proc = subprocess.run([str(RERUN), "rrd", "verify", str(path)], capture_output=True, text=True,
                          timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert json.loads((path.parent / "summary.json").read_text())["sim_s"] == pytest.approx(300.0, abs=1.0)


def test_png_encoder_round_trips() -> None:
    from sim.recorder import encode_png

    rng = np.random.default_rng(0)
    for img in (rng.integers(0, 256, (7, 5), dtype=np.uint8), rng.integers(0, 256, (4, 6, 3), dtype=np.uint8),
                rng.integers(0, 256, (3, 3, 4), dtype=np.uint8)):
        data = encode_png(img)
        ch = 1 if img.ndim == 2 else img.shape[2]
        h, w = img.shape[:2]
        raw = np.frombuffer(zlib.decompress(data[8 + 25 + 8: -12]), np.uint8).reshape(h, w * ch + 1)
        assert np.all(raw[:, 0] == 1)
        rows = raw[:, 1:].astype(np.int64)
        out = np.zeros_like(rows)
        for x in range(w * ch):  # undo the Sub filter
            out[:, x] = (rows[:, x] + (out[:, x - ch] if x >= ch else 0)) % 256
        assert np.array_equal(out.reshape(img.shape), img)


def test_compare_and_chaos_pictures(tmp_path) -> None:
    from missions.pictures import chaos_picture, compare_picture

    t = np.arange(0.0, 1800.0, 5.0)
    runs = [{"seed": s, "sim_s": 1800.0,
             "coverage": {"t99_s": None if s == 3 else 900.0 + 60 * s,
                          "curve": [[a, b] for a, b in zip(t, 1 - np.exp(-t / (200 * s)), strict=True)]}}
            for s in (1, 2, 3)]
    rep = {"mission": "esric", "seeds": [1, 2, 3], "planners": {"paper": {"runs": runs}, "greedy": {"runs": runs}}}
    for path in (compare_picture(rep, tmp_path / "compare.png"),
                 chaos_picture({"mission": "esric", "runs": [{"seed": 1, "lost": 0, "double_owned": 1,
                                                              "converge_s": 4.0}, {"seed": 2}],
                                "totals": {}}, tmp_path / "chaos.png")):
        data = path.read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 2000


def test_onboard_camera_frames_are_jpegs_of_each_robot(chunks) -> None:
    for r in ROBOTS:
        rows = sum(c.num_rows for c in chunks[f"/images/onboard/{r}"])
        assert rows >= 300 // 30, (r, rows)  # every 30 s, and at the end
    rb = chunks["/images/onboard/spot"][-1].to_record_batch()
    blob = bytes(rb.column("EncodedImage:blob").to_pylist()[-1][0])
    assert blob[:3] == b"\xff\xd8\xff"  # JPEG


def test_mission_control_map_is_in_its_own_view(chunks) -> None:
    rows = sum(c.num_rows for c in chunks["/maps/mc/elevation"])
    assert rows >= 3  # it changes as the uplinks arrive: snapshots every 120 s and at the end
