"""Wall scenes at both levels: the hydro temperature-jump condition, ``dsmc run`` and ``granhydro compare``.

* ``walls.temperature_jump = true`` (Smoluchowski's first-order jump, docs/walls.md): at the marched
  steady state the wall temperature satisfies ``T_f - T_w = -c q_in sqrt(T_f) / p_w`` with the
  solver's own measured wall heat flux (to 1e-6), the energy balance holds (1e-6); and (validate)
  because the bulk equations of hard spheres without gravity are homogeneous in T (no intrinsic time
  scale), the profiles are those of the no-jump run with T scaled by one constant and n unchanged
  (1e-6, measured 2e-8): an independent check of the jump's implementation through a symmetry.
* ``dsmc run`` runs a shipped wall case (wall columns in diagnostics.csv); the numpy kernel is
  refused (exit 2, one line, nothing written).
* ``granhydro compare`` of a small heated-plates scene writes compare_walls.csv / .png and prints the
  temperature jump (a smoke test: 2 replicas are no statistics).
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from granhydro.cli import main
from granhydro.output import read_csv
from granhydro.scene import load_scene

OV = ["domain.cells=8", "domain.length=6.0"]


def _steady(jump: bool):
    from granhydro.solver import Simulation

    sim = Simulation(load_scene("heated_plates_1d.toml", OV + [f"walls.temperature_jump={str(jump).lower()}"]))
    sim.march(tol=1e-8)
    return sim


def test_temperature_jump_condition_at_the_steady_state():
    from granhydro.closures import transport
    from granhydro.walls.conditions import JUMP_COEFF

    jump = _steady(True)
    f1 = jump.fields()
    b = jump.energy_budget()
    assert abs(b["wall_heat"] - b["dissipation"]) < 1e-6 * b["dissipation"]
    # the Robin condition at the fixed point, against the measured wall heat flux (per unit area, into the gas)
    m = jump.model
    for side, lo in (("x_lo", True), ("x_hi", False)):
        cond = m.sides[0][0 if lo else 1]
        T_f = float(cond.face_T(1)[0])
        cells = m.grid.lo_cells[0] if lo else m.grid.hi_cells[0]
        n_w = float(m._n_wall(f1["n"], 0, cells, lo)[0])
        p_w = float(transport(n_w, T_f, jump.alpha, jump.closure, jump.transport).p)
        q_in = b["walls"][side]
        assert T_f < 0.95  # a real jump: the gas at the wall is well below T_w = 1
        assert abs((T_f - 1.0) + JUMP_COEFF * q_in * math.sqrt(T_f) / p_w) < 1e-6


@pytest.mark.validate
def test_temperature_jump_keeps_the_hard_sphere_scaling():
    """Without gravity the jump run is the no-jump run with T scaled by one constant, n unchanged."""
    f0, f1 = _steady(False).fields(), _steady(True).fields()
    assert np.max(np.abs(f1["n"] / f0["n"] - 1)) < 1e-6
    ratio = f1["T"] / f0["T"]
    assert np.ptp(ratio) < 1e-6 * ratio.mean() and ratio.mean() < 0.95


def test_dsmc_run_accepts_a_wall_case(tmp_path, capsys):
    from dsmc.cli import main as dsmc_main

    out = tmp_path / "run"
    rc = dsmc_main(["run", "vibrated_bed_1d.toml", "stop.scaled_time=2", "dsmc.particles=2000", "dsmc.replicas=1",
                    "output.vtk=false", "--out", str(out), "--no-progress"])
    assert rc == 0, capsys.readouterr().err
    cols, meta = read_csv(out / "diagnostics.csv")
    for k in ("wall_energy_in", "wall_energy_x_lo", "collisional_loss", "potential_energy", "wall_impulse_x_hi"):
        assert k in cols, k
    assert np.all(np.asarray(cols["outside"], float) == 0)
    assert float(meta["T_w"]) == 1.0 and float(meta["gravity"]) == 0.1
    assert "s = nu_0 t" in meta["time_unit"]


def test_dsmc_run_refuses_walls_on_the_numpy_kernel(tmp_path, capsys):
    from dsmc.cli import main as dsmc_main

    out = tmp_path / "run"
    rc = dsmc_main(["run", "heated_plates_1d.toml", "dsmc.kernel=numpy", "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "dsmc.kernel" in err[0] and not out.exists()


def test_compare_heated_plates_smoke(tmp_path, capsys):
    out = tmp_path / "cmp"
    rc = main(["compare", "heated_plates_1d.toml", "--particles", "2000", "--replicas", "2", "--out", str(out),
               "--no-progress", "domain.cells=8", "stop.scaled_time=8", "output.snapshot_interval=8", "dsmc.window=4"])
    text = capsys.readouterr().out
    assert rc == 0
    assert "temperature jump at x_lo" in text and "hydro with the jump condition" in text
    cols, meta = read_csv(out / "compare_walls.csv")
    for k in ("x", "n_hydro", "T_hydro", "n_dsmc", "n_dsmc_stderr", "T_dsmc", "T_dsmc_stderr", "T_hydro_jump",
              "T_diff_in_stderr", "T_jump_diff_in_stderr"):
        assert k in cols and len(cols[k]) == 8, k
    assert np.all(np.isfinite(np.asarray(cols["T_dsmc_stderr"], float)))
    assert "T_jump_x_lo" in meta and float(meta["alpha"]) == 0.9
    assert (out / "compare_walls.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # a wall run is not a freely cooling gas: no HCS cooling rate or Haff time in its headers (compare and DSMC)
    _, dmeta = read_csv(out / "dsmc" / "diagnostics.csv")
    for m in (meta, dmeta):
        assert "zeta_star" not in m and "t0_haff" not in m and "nu0" in m
    # a window longer than half the run: warned before the runs (the averages reach into the start-up transient),
    # and the summary's window starts at s = 0, not before
    with pytest.warns(UserWarning, match=r"window, 20 \(dsmc.window = 20, at most output.snapshot_interval\), is more "
                                         r"than half of stop.scaled_time = 8"):
        rc = main(["compare", "heated_plates_1d.toml", "--particles", "2000", "--out", str(tmp_path / "w"),
                   "--no-progress", "domain.cells=8", "stop.scaled_time=8", "dsmc.window=20"])
    assert rc == 0 and "dsmc rates over s in [0, " in capsys.readouterr().out


def test_compare_wall_cells_are_next_to_the_thermal_and_no_slip_walls_only():
    """The wall cells of the printed comparison: the cells next to a thermal or no-slip wall, never the cell under a
    specular wall (a mirror: no wall layer); the bulk is more than l from both walls."""
    from granhydro.scene import WallKind
    from granhydro.walls.compare import profile_regions

    x = (np.arange(10) + 0.5) * 2.0  # cell centres on [0, 20]
    bulk, wall = profile_regions(x, 20.0, 3.0, (WallKind.THERMAL, WallKind.SPECULAR))  # the heated bed's floor and lid
    assert wall.tolist() == [True] + [False] * 9
    assert bulk.tolist() == [False, False] + [True] * 6 + [False, False]
    _, wall = profile_regions(x, 20.0, 3.0, (WallKind.NO_SLIP, WallKind.THERMAL))
    assert wall.tolist() == [True] + [False] * 8 + [True]
    _, wall = profile_regions(x, 20.0, 3.0, ("specular", "specular"))
    assert not wall.any()


def test_2d_heated_bed_case_builds_and_runs_at_both_levels():
    """cases/heated_bed_2d.toml: the hydro wall solver and the DSMC take a few steps; mass exactly kept."""
    from dsmc.engine import SceneDSMC
    from granhydro.solver import Simulation

    scene = load_scene("heated_bed_2d.toml", ["dsmc.particles=4000"])
    sim = Simulation(scene)
    assert type(sim).__name__ == "WallSimulation" and sim.grid.dimension == 2
    m0 = float(np.sum(sim.Q[0]))
    for _ in range(3):
        sim.advance(min(sim.step_limits().values()))
    assert abs(float(np.sum(sim.Q[0])) / m0 - 1) < 1e-13 and sim.energy_budget()["wall_heat"] > 0
    d = SceneDSMC(scene, 0)
    for _ in range(20):
        d.step()
    r = d.diagnostics()
    assert d.x.shape == (2, 4000) and r["outside"] == 0 and r["wall_energy_x_lo"] != 0.0
    assert np.all((d.x[1] >= 0) & (d.x[1] < 40.0)) and r["wall_energy_x_hi"] == 0.0
