"""Sweeps and replica ensembles on a local Dask cluster of 2 workers against in-process runs."""
import functools
import json
import sys
import time
import tomllib
import uuid
from pathlib import Path

import numpy as np
import pytest

distributed = pytest.importorskip("dask.distributed")
import cloudpickle  # noqa: E402  (comes with dask)
import dask  # noqa: E402

from granhydro.stability import LinearHCS  # noqa: E402
from granhydro.sweep import (  # noqa: E402
    DONE,
    FAILED,
    combine_replicas,
    replica_seeds,
    run_replicas,
    run_sweep,
)
from granhydro.output import read_csv  # noqa: E402

# the toy runners below live in this test module, which the workers cannot import: ship them by value
cloudpickle.register_pickle_by_value(sys.modules[__name__])

BASE = """[material]
alpha = 0.9
phi = 0.1
[box]
L = 60.0
"""
VARY = ["alpha=0.5:0.8:3", "phi=0.05,0.2"]  # 6 cases
NAMES = [f"alpha={a}_phi={p}" for a in ("0.5", "0.65", "0.8") for p in ("0.05", "0.2")]


@pytest.fixture(scope="module")
def client():
    # a worker that dies fails its case at once instead of being retried three times
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=40
        )
        c = distributed.Client(cluster)
    yield c
    c.close()
    cluster.close()


def toy_runner(case_text, outdir, log_dir):
    """'Measures' the linear theory of the case, writes a field file; logs each execution.

    ``log_dir/faults.json`` (if present) makes it fail, die or be interrupted at one alpha:
    a fault outside the case and the runner, as a node failure or a Ctrl-C would be.
    """
    faults = Path(log_dir) / "faults.json"
    faults = json.loads(faults.read_text()) if faults.exists() else {}
    fail_alpha, interrupt_alpha, die_alpha = (faults.get(k) for k in ("fail", "interrupt", "die"))
    if "hold_after" in faults:  # executions past the first hold_after wait (at most 30 s) for log_dir/../release
        tickets = Path(log_dir).parent / "tickets"
        tickets.mkdir(exist_ok=True)
        k = 0
        while True:  # an exclusive-create ticket: the k-th execution to start, across the worker processes
            try:
                (tickets / str(k)).open("x").close()
                break
            except FileExistsError:
                k += 1
        deadline = time.time() + 30
        while k >= faults["hold_after"] and not (Path(log_dir).parent / "release").exists() and time.time() < deadline:
            time.sleep(0.02)
    case = tomllib.loads(case_text)
    a, phi, L = case["material"]["alpha"], case["material"]["phi"], case["box"]["L"]
    (Path(log_dir) / f"{Path(outdir).name}.{uuid.uuid4().hex}").write_text("ran")
    (Path(outdir) / "partial.dat").write_text("half")
    if a == interrupt_alpha:
        raise KeyboardInterrupt
    if a == die_alpha:
        import os

        os._exit(3)
    if a == fail_alpha:
        raise FloatingPointError(f"negative temperature at alpha = {a}")
    b = LinearHCS(a, phi).box(L)
    rng = np.random.default_rng(int(a * 1000 + phi * 100))  # deterministic per case
    (Path(outdir) / "field.npy").write_bytes(rng.random(64).tobytes())
    return {"shear_rate": b["shear_rate"], "longitudinal_rate": b["longitudinal_rate"], "noise": float(rng.random())}


def _runner(tmp_path, **faults):
    log = tmp_path / "log"
    log.mkdir(parents=True, exist_ok=True)
    set_faults(log, **faults)
    return functools.partial(toy_runner, log_dir=str(log)), log


def set_faults(log, **faults):
    (log / "faults.json").write_text(json.dumps(faults))


def _executions(log, since=frozenset()):
    out = {}
    for p in log.iterdir():
        if p.name == "faults.json" or p.name in since:
            continue
        name = p.name.rsplit(".", 1)[0]
        out[name] = out.get(name, 0) + 1
    return out


def _snapshot(log):
    return frozenset(p.name for p in log.iterdir())


def _summaries(out):
    return {d.name: json.loads((d / DONE).read_text())["summary"] for d in sorted(Path(out).iterdir()) if (d / DONE).exists()}


def test_dask_sweep_equals_serial_and_case_by_case(client, tmp_path):
    runner, _ = _runner(tmp_path)
    r_serial = run_sweep(BASE, VARY, tmp_path / "serial", runner, None, progress=False)
    r_dask = run_sweep(BASE, VARY, tmp_path / "dask", runner, client, progress=False)
    assert r_serial.counts == r_dask.counts == {"done": 6}
    s, d = _summaries(tmp_path / "serial"), _summaries(tmp_path / "dask")
    assert sorted(s) == sorted(NAMES) and s == d  # bit-identical
    # and each equals the case run alone, one by one, outside any sweep
    for name in NAMES:
        text = (tmp_path / "dask" / name / "case.toml").read_text()
        alone = tmp_path / "alone" / name
        alone.mkdir(parents=True)
        assert runner(text, alone) == d[name]
        assert (alone / "field.npy").read_bytes() == (tmp_path / "dask" / name / "field.npy").read_bytes()
    # the summary tables agree, and carry the linear theory beside the measurement
    cs, ms = read_csv(tmp_path / "serial" / "summary.csv")
    cd, _ = read_csv(tmp_path / "dask" / "summary.csv")
    for k in cs:
        if k != "elapsed_s":
            assert list(cs[k]) == list(cd[k]), k
    assert list(cs["case"]) == NAMES
    for i, name in enumerate(NAMES):
        lin = LinearHCS(cs["alpha"][i], cs["phi"][i]).box(60.0)
        assert cs["theory_shear_rate"][i] == pytest.approx(lin["shear_rate"], rel=1e-12)
        assert cs["shear_rate"][i] == pytest.approx(cs["theory_shear_rate"][i], rel=1e-12)
    assert ms["alpha"] == "0.9" and "units" in ms and ms["sweep_varied"] == "alpha phi"
    assert (tmp_path / "dask" / "summary.png").stat().st_size > 1000


@pytest.mark.parametrize("mode", ["serial", "dask"])
def test_failed_case_is_reported_and_others_finish(client, tmp_path, mode):
    runner, log = _runner(tmp_path, fail=0.65)
    res = run_sweep(BASE, VARY, tmp_path / "out", runner, client if mode == "dask" else None, progress=False)
    assert res.counts == {"done": 4, "failed": 2}
    bad = {o.name: o for o in res.failed}
    assert sorted(bad) == ["alpha=0.65_phi=0.05", "alpha=0.65_phi=0.2"]
    for name, o in bad.items():
        assert "FloatingPointError: negative temperature at alpha = 0.65" == o.error
        f = json.loads((tmp_path / "out" / name / FAILED).read_text())
        assert "toy_runner" in f["traceback"] and not (tmp_path / "out" / name / DONE).exists()
    cols, _ = read_csv(tmp_path / "out" / "summary.csv")
    st = dict(zip(cols["case"], cols["status"]))
    assert st["alpha=0.65_phi=0.05"] == "failed" and st["alpha=0.5_phi=0.05"] == "done"
    err = dict(zip(cols["case"], cols["error"]))
    assert "negative temperature" in err["alpha=0.65_phi=0.2"]
    # the rerun, the fault gone, redoes only the two failed cases
    set_faults(log)
    snap = _snapshot(log)
    res2 = run_sweep(BASE, VARY, tmp_path / "out", runner, client if mode == "dask" else None, progress=False)
    assert res2.counts == {"skipped": 4, "done": 2}
    assert _executions(log, snap) == {"alpha=0.65_phi=0.05": 1, "alpha=0.65_phi=0.2": 1}
    assert not (tmp_path / "out" / "alpha=0.65_phi=0.2" / FAILED).exists()


def test_serial_interruption_then_rerun_completes_only_what_was_missing(tmp_path):
    runner, log = _runner(tmp_path, interrupt=0.65)  # Ctrl-C while the 3rd case runs
    res = run_sweep(BASE, VARY, tmp_path / "out", runner, None, progress=False)
    assert res.interrupted
    assert [o.status for o in res.outcomes] == ["done", "done"] + ["cancelled"] * 4
    before = {n: (tmp_path / "out" / n / DONE).read_bytes() for n in NAMES[:2]}
    assert (tmp_path / "out" / NAMES[2] / "partial.dat").exists()  # the cut-short case is partial
    assert not (tmp_path / "out" / NAMES[2] / DONE).exists()
    set_faults(log)
    snap = _snapshot(log)
    res2 = run_sweep(BASE, VARY, tmp_path / "out", runner, None, progress=False)
    assert _executions(log, snap) == {n: 1 for n in NAMES[2:]}
    assert res2.counts == {"skipped": 2, "done": 4}
    assert {n: (tmp_path / "out" / n / DONE).read_bytes() for n in NAMES[:2]} == before  # untouched
    # a third run does nothing
    snap = _snapshot(log)
    assert run_sweep(BASE, VARY, tmp_path / "out", runner, None, progress=False).counts == {"skipped": 6}
    assert _executions(log, snap) == {}
    # a changed base case makes every case stale: all are redone
    snap = _snapshot(log)
    assert run_sweep(BASE.replace("60.0", "61.0"), VARY, tmp_path / "out", runner, None, progress=False).counts == {"done": 6}
    assert _executions(log, snap) == {n: 1 for n in NAMES}


def test_dask_interruption_cancels_pending_and_rerun_completes_the_rest(client, tmp_path):
    # 6 cases on 2 workers; the first 2 to start run at once, the others wait for the release below,
    # so that the Ctrl-C after the first 2 outcomes finds 4 unfinished cases whatever the machine's load
    runner, log = _runner(tmp_path, hold_after=2)
    seen = []

    def ctrl_c_after_two(outcome):
        seen.append(outcome.name)
        if len(seen) == 2:
            raise KeyboardInterrupt

    res = run_sweep(BASE, VARY, tmp_path / "out", runner, client, progress=False, on_outcome=ctrl_c_after_two)
    assert res.interrupted and res.counts["done"] == 2
    (tmp_path / "release").write_text("")  # the cases a worker had started may finish now
    deadline = time.time() + 30  # cases already running on a worker finish (dask cannot stop them)
    while client.processing() and any(client.processing().values()) and time.time() < deadline:
        time.sleep(0.05)
    # a task the scheduler no longer lists may still be writing its log entry: wait until quiet
    quiet_since, last = time.time(), _snapshot(log)
    while time.time() - quiet_since < 1.5 and time.time() < deadline:
        time.sleep(0.1)
        now = _snapshot(log)
        if now != last:
            quiet_since, last = time.time(), now
    complete = {n for n in NAMES if (tmp_path / "out" / n / DONE).exists()}
    assert set(seen) <= complete and len(complete) <= 4  # the pending cases were cancelled
    assert res.counts.get("cancelled", 0) == 4
    set_faults(log)
    before = {n: (tmp_path / "out" / n / DONE).read_bytes() for n in complete}
    snap = _snapshot(log)
    res2 = run_sweep(BASE, VARY, tmp_path / "out", runner, client, progress=False)
    assert set(_executions(log, snap)) == set(NAMES) - complete
    assert all(v == 1 for v in _executions(log, snap).values())
    assert res2.counts == {"skipped": len(complete), "done": 6 - len(complete)}
    assert {n: (tmp_path / "out" / n / DONE).read_bytes() for n in complete} == before


def _toy_replica(seed, n=2000, steps=5):
    """A stand-in for a DSMC run: a Haff-like decay with Gaussian noise and a label."""
    rng = np.random.default_rng(seed)
    v = rng.standard_normal((n, 3))
    T = [float((v**2).mean() / 3)]
    for _ in range(steps):
        v *= 0.95
        v += 0.01 * rng.standard_normal((n, 3))
        T.append(float((v**2).mean() / 3))
    return {"T": np.array(T), "a2": float(0.6 * (v**4).mean() / (v**2).mean() ** 2 - 1), "closure": "boltzmann"}


@pytest.mark.parametrize("mode", ["serial", "dask"])
def test_replica_mean_equals_mean_of_replicas_run_alone(client, mode):
    seeds = replica_seeds(11, 6)
    assert seeds == [11, 12, 13, 14, 15, 16]
    results = run_replicas(_toy_replica, seeds, client if mode == "dask" else None)
    alone = [_toy_replica(s) for s in seeds]
    for r, a in zip(results, alone):
        np.testing.assert_array_equal(r["T"], a["T"])
    st = combine_replicas(results)
    assert st.n == 6 and st.mean["closure"] == "boltzmann" and st.stderr["closure"] is None
    Ts = np.array([a["T"] for a in alone])
    np.testing.assert_allclose(st.mean["T"], Ts.sum(axis=0) / 6, rtol=1e-14)
    np.testing.assert_allclose(st.stderr["T"], np.sqrt(((Ts - Ts.mean(0)) ** 2).sum(0) / 5 / 6), rtol=1e-12)
    a2 = [a["a2"] for a in alone]
    assert st.mean["a2"] == pytest.approx(sum(a2) / 6, rel=1e-14)
    assert st.stderr["a2"] == pytest.approx(np.std(a2, ddof=1) / np.sqrt(6), rel=1e-12)
    assert np.all(st.stderr["T"][1:] > 0)  # independent seeds really differ


def test_worker_death_fails_only_that_case(client, tmp_path):
    runner, log = _runner(tmp_path, die=0.8)
    res = run_sweep(BASE, ["alpha=0.5,0.8", "phi=0.05"], tmp_path / "out", runner, client, progress=False)
    st = {o.name: o for o in res.outcomes}
    assert st["alpha=0.5_phi=0.05"].status == "done"
    assert st["alpha=0.8_phi=0.05"].status == "failed" and "KilledWorker" in st["alpha=0.8_phi=0.05"].error
    assert (tmp_path / "out" / "alpha=0.8_phi=0.05" / FAILED).exists()
    client.wait_for_workers(2, timeout=30)  # the nanny restarts the dead worker


SHEAR = """[material]
alpha = 0.9
phi = 0.1
[domain]
dimension = 1
length = 2.0
length_unit = "L_perp"
cells = 16
[initial]
kind = "shear"
amplitude = 1e-3
[stop]
scaled_time = 20.0
[output]
diagnostics_every = 2
vtk = false
"""


def test_solver_sweep_on_dask_equals_the_cases_run_alone(client, tmp_path):
    from granhydro.scene import parse_scene
    from granhydro.solver import build
    from granhydro.sweep.runners import measure

    vary = ["material.alpha=0.7,0.9", "domain.length=1.5,3"]
    res = run_sweep(SHEAR, vary, tmp_path / "dask", "solver", client, progress=False)
    assert res.counts == {"done": 4}
    d = _summaries(tmp_path / "dask")
    for name, summ in d.items():
        text = (tmp_path / "dask" / name / "case.toml").read_text()  # the solver's resolved scene
        sim = build(parse_scene(text))
        sim.run(out=None, progress=False)
        alone = measure(sim.history_columns(), sim.scene)
        assert {k: v for k, v in summ.items() if k != "steps"} == pytest.approx(alone, rel=0, abs=0, nan_ok=True)


def _dsmc_replica(seed):
    from dsmc.hcs import HCSConfig, HCSRun

    sim = HCSRun(HCSConfig(alpha=0.8, phi=0.01, particles=1000, seed=seed))
    sim.run(4.0)
    se = sim.series()
    return {"log_T_end": float(se["log_T"][-1]), "a2_end": float(se["a2"][-1]), "C_end": float(se["collisions_per_particle"][-1])}


def test_dsmc_replica_mean_equals_the_mean_of_replicas_run_alone(client):
    pytest.importorskip("dsmc.hcs")
    seeds = replica_seeds(5, 4)
    st = combine_replicas(run_replicas(_dsmc_replica, seeds, client))
    alone = [_dsmc_replica(s) for s in seeds]
    for k in ("log_T_end", "a2_end"):
        vals = np.array([a[k] for a in alone])
        assert st.mean[k] == pytest.approx(vals.mean(), rel=1e-14, abs=1e-15)
        assert st.stderr[k] == pytest.approx(vals.std(ddof=1) / 2.0, rel=1e-12)
        assert st.stderr[k] > 0
