"""The engines behind compare / chaos / sweep: the local process pool and Dask distributed
give the same results; a failed run is reported, not fatal; bad input stops before any run."""

from __future__ import annotations

import json
import math
import os
import sys

import pytest

from missions.cli import USAGE_ERROR, main
from missions.engines import EngineError, Job, make_engine
from missions.sweep import deterministic, parse_grid, points, split_values

SHORT = ["--duration", "20"]


def _sweep(tmp_path, name: str, *extra: str) -> tuple[int, dict]:
    out = tmp_path / name
    rc = main(["sweep", "esric", "--grid", "planner.depth=1,3", "--seeds", "1,2", *SHORT,
               "--out", str(out), *extra])
    return rc, json.loads((out / "sweep.json").read_text())


def _jobs() -> list[Job]:
    # Standard-library functions: importable by any worker, whatever its start method.
    return [Job(("a", 1), math.sqrt, (16.0,)), Job(("a", 2), math.sqrt, (-1.0,)),
            Job(("b", 1), int, ("12",)), Job(("b", 2), sys.exit, ("bye",))]


def _check(outcomes) -> None:
    assert [o.key for o in outcomes] == [("a", 1), ("a", 2), ("b", 1), ("b", 2)]  # jobs' order
    assert [o.value for o in outcomes] == [4.0, None, 12, None]
    assert [o.error for o in outcomes] == [None, "ValueError: math domain error", None,
                                           "SystemExit: bye"]
    assert "Traceback" in outcomes[1].traceback


def test_local_engine_reports_a_failed_job_and_goes_on() -> None:
    seen = []
    with make_engine("local", workers=2) as eng:
        out = eng.run(_jobs(), lambda o, done, total: seen.append((o.key, done, total)))
    _check(out)
    assert sorted(k for k, _, _ in seen) == [("a", 1), ("a", 2), ("b", 1), ("b", 2)]
    assert sorted(d for _, d, _ in seen) == [1, 2, 3, 4] and {t for *_, t in seen} == {4}


def test_local_engine_reports_a_dead_worker() -> None:
    with make_engine("local", workers=1) as eng:
        out = eng.run([Job((0,), os._exit, (3,), "dies"), Job((1,), math.sqrt, (4.0,))])
    assert out[0].error and out[0].error.startswith("worker lost: BrokenProcessPool")
    assert [o.key for o in out] == [(0,), (1,)]


def test_dask_engine_reports_a_failed_job_and_goes_on() -> None:
    pytest.importorskip("distributed")
    with make_engine("dask", workers=2) as eng:
        _check(eng.run(_jobs()))


def test_local_and_dask_sweeps_give_identical_rows(tmp_path, capsys) -> None:
    # The floor, small: 2 grid points x 2 seeds of a 20 s ESRIC, on the process pool
    # and on a local 2-worker Dask cluster. Everything but the timing figures is equal.
    pytest.importorskip("distributed")
    rc_l, local = _sweep(tmp_path, "local")
    rc_d, dask = _sweep(tmp_path, "dask", "--engine", "dask", "--workers", "2")
    assert rc_l == rc_d == 0
    assert local["failed"] == dask["failed"] == 0 and (local["engine"], dask["engine"]) == ("local", "dask")
    rows_l, rows_d = ([deterministic(r) for r in x["rows"]] for x in (local, dask))
    assert rows_l == rows_d
    assert [(r["point"], r["seed"]) for r in local["rows"]] == [(0, 1), (0, 2), (1, 1), (1, 2)]
    assert [r["overrides"] for r in local["rows"]][::2] == [{"planner.depth": 1}, {"planner.depth": 3}]
    assert all(r["coverage_final"] > 0 and r["wall_s"] > 0 for r in local["rows"])
    for p_l, p_d in zip(local["points"], dask["points"], strict=True):
        assert {k: v for k, v in p_l.items() if k not in ("real_time_factor", "wall_s")} == \
            {k: v for k, v in p_d.items() if k not in ("real_time_factor", "wall_s")}
        assert set(p_l["t99_s"]) == {"median", "min", "max", "reached"}
    cap = capsys.readouterr()
    assert "planner.depth" in cap.out and "t99 s" in cap.out  # the table
    assert cap.err.count("[4/4]") == 2  # a progress line per finished run, per engine


def test_chaos_is_identical_on_both_engines(tmp_path) -> None:
    pytest.importorskip("distributed")
    reports = []
    for eng in ("local", "dask"):
        out = tmp_path / eng
        main(["chaos", "esric", "--seeds", "1,2", "--duration", "10", "--out", str(out),
              "--engine", eng])
        reports.append(json.loads((out / "chaos.json").read_text()))
    assert all(r["faults"] for r in reports[0]["runs"])  # the faults are drawn in the worker
    assert reports[0]["runs"] == reports[1]["runs"] and reports[0]["totals"] == reports[1]["totals"]


@pytest.mark.slow
def test_compare_is_identical_on_both_engines(tmp_path) -> None:
    pytest.importorskip("distributed")
    got = []
    for eng in ("local", "dask"):
        out = tmp_path / eng
        assert main(["compare", "esric", "--planners", "paper,greedy", "--seeds", "1,2",
                     "--duration", "30", "--out", str(out), "--engine", eng]) == 0
        rep = json.loads((out / "compare.json").read_text())
        got.append({p: [{k: r[k] for k in ("coverage", "tasks", "science", "reliability")}
                        for r in d["runs"]] for p, d in rep["planners"].items()})
    assert got[0] == got[1]


def test_a_failing_grid_point_is_reported_not_fatal(tmp_path, capsys) -> None:
    # team[0].start.x=1000 passes the schema but not the build (outside the world): those
    # runs fail in the worker, the others run, exit 0.
    out = tmp_path / "s"
    rc = main(["sweep", "esric", "--grid", "team[0].start.x=8.5,1000", "--seeds", "1",
               "--duration", "5", "--out", str(out)])
    rep = json.loads((out / "sweep.json").read_text())
    assert rc == 0 and rep["failed"] == 1 and rep["runs"] == 2
    ok, bad = rep["rows"]
    assert ok["error"] is None and ok["coverage_final"] > 0
    assert bad["error"].startswith("ScenarioError: team[0].start") and bad["t99_s"] is None
    assert rep["points"][1]["failed"] == 1 and rep["points"][1]["t99_s"]["median"] is None
    assert "failed: ScenarioError" in capsys.readouterr().err


def test_a_sweep_where_every_run_fails_exits_non_zero(tmp_path) -> None:
    out = tmp_path / "s"
    rc = main(["sweep", "esric", "--grid", "team[0].start.x=1000", "--seeds", "1",
               "--duration", "5", "--out", str(out)])
    assert rc == 1 and json.loads((out / "sweep.json").read_text())["failed"] == 1


@pytest.mark.parametrize(("grid", "says"), [
    ("planner.depth=1,-3", "--grid point planner.depth=-3 planner.period_s=1: esric.yaml: planner.depth: expected a value greater than or equal to 1"),
    ("planner.dpth=1,2", "--grid point planner.dpth=1 planner.period_s=1: esric.yaml: planner.dpth: unknown field"),
    ("planner.depth=1,[", "--grid point planner.depth=[ planner.period_s=1: planner.depth: the value '[' is not valid YAML"),
    ("planner.depth", "--grid 'planner.depth': expected KEY=V1,V2,..."),
    ("planner.depth=1,,2", "--grid planner.depth: expected comma-separated values"),
    ("seed=1,2", "--grid seed: give the seeds with --seeds"),
])
def test_a_bad_grid_fails_before_any_run(tmp_path, capsys, grid: str, says: str) -> None:
    out = tmp_path / "s"
    rc = main(["sweep", "esric", "--grid", grid, "--grid", "planner.period_s=1,2",
               "--seeds", "1", "--duration", "5", "--out", str(out)])
    cap = capsys.readouterr()
    assert rc == USAGE_ERROR and len(cap.err.strip().splitlines()) == 1, cap.err
    assert says in cap.err and "Traceback" not in cap.err
    assert "run(s) on" not in cap.err and not out.exists()  # nothing started, nothing written


def test_without_the_extra_engine_dask_says_how_to_install_it(tmp_path, capsys, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` fails
    with pytest.raises(EngineError, match=r"pip install -e \"\.\[cluster\]\""):
        make_engine("dask")
    out = tmp_path / "s"
    rc = main(["sweep", "esric", "--seeds", "1", "--duration", "5", "--out", str(out),
               "--engine", "dask"])
    err = capsys.readouterr().err.strip()
    assert rc == USAGE_ERROR and len(err.splitlines()) == 1
    assert err.startswith("fieldsim: error: --engine dask needs Dask distributed") and "[cluster]" in err
    assert not out.exists()


def test_address_is_for_a_cluster_engine(tmp_path, capsys) -> None:
    rc = main(["chaos", "esric", "--seeds", "1", "--duration", "5", "--out", str(tmp_path / "c"),
               "--address", "tcp://127.0.0.1:8786"])
    err = capsys.readouterr().err.strip()
    assert rc == USAGE_ERROR and "--address is for a cluster engine" in err


def test_grid_values_split_like_yaml_values() -> None:
    assert split_values("1, 2,[3, 4],{a: 1, b: 2},'x,y'") == ["1", "2", "[3, 4]", "{a: 1, b: 2}", "'x,y'"]
    grid = parse_grid(["planner.depth=1,2,3", "planner.period_s=1,2"])
    pts = points(grid)
    assert len(pts) == 6 and pts[0] == [("planner.depth", "1"), ("planner.period_s", "1")]
    assert pts[1] == [("planner.depth", "1"), ("planner.period_s", "2")]
    assert points([]) == [[]]  # no grid: the base scenario over the seeds


def _summary(**extra) -> dict:
    robot = {"falls": 1, "slips": 2}
    return {"coverage": {"t99_s": 500.0, "t95_s": 400.0, "final": 0.995},
            "reliability": {"lost": 0, "double_owned": 0}, "robots": {"a": robot, "b": robot},
            "sim_s": 510.0, "real_time_factor": 4.0, "wall_s": 127.5, **extra}


def test_a_sweep_row_takes_the_figures_each_mission_has() -> None:
    # ENRICH has no science term: every run of an ENRICH sweep failed on it (KeyError).
    from missions.sweep import run_figures

    indoor = run_figures(_summary(
        fixtures={"verified_by_robots": 4}, dead_zones={"queued_at_end": 0},
        radiation={"sources": [{"error_m": 0.2}, {"error_m": 0.7}]},
        floor={"floor_mapped_fraction": 0.998}))
    assert indoor["floor_mapped"] == 0.998
    assert indoor["rocks_analysed"] is None and indoor["t80_science_s"] is None
    assert (indoor["fixtures_verified"], indoor["queued_at_end"], indoor["source_error_max_m"]) == (4, 0, 0.7)
    assert indoor["falls"] == 2 and indoor["slips"] == 4
    outdoor = run_figures(_summary(science={"rocks_analysed": 9, "t80_science_s": 300.0}))
    assert outdoor["rocks_analysed"] == 9 and outdoor["fixtures_verified"] is None
    assert outdoor["floor_mapped"] is None
    # A source never located reads None, not the largest of the others.
    missed = run_figures(_summary(radiation={"sources": [{"error_m": 0.2}, {"error_m": None}]}))
    assert missed["source_error_max_m"] is None
