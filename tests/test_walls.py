"""The wall solver (granhydro.walls): FiPy boundary conditions, conservation, steady states.

* the numpy twin of the implicit FiPy operator equals FiPy's residual (so the IMEX fixed point is
  the steady state of the discrete equations);
* mass is conserved to round-off in a closed box (2D, every wall type, gravity);
* between two heated plates, the time-marched steady state balances wall input and dissipation
  to 1e-3 and converges to the independent solve_bvp profile at a fitted order ~2;
* a heated bed under gravity (thermal floor, specular lid) matches its BVP;
* a 2D box uniform along its periodic axis holds the 1D steady state;
* bad input: exit 2, one line, nothing written.
"""
import math

import numpy as np
import pytest

from granhydro.cli import main
from granhydro.closures import n_from_phi
from granhydro.scene import SceneError, parse_scene
from granhydro.solver import build
from granhydro.walls import WallSimulation
from granhydro.walls.steady import steady_profile

PLATES = """
[material]
alpha = 0.9
phi = 0.05
[domain]
dimension = 1
length = 10.0
length_unit = "l"
cells = 32
[initial]
kind = "hcs"
[numerics]
variables = "physical"
time_scheme = "fipy_euler"
cfl = 1.5
solver = "lu"
[walls]
x_lo = "thermal"
x_hi = "thermal"
T_w = 1.0
[output]
vtk = false
progress = false
"""

BED = """
[material]
alpha = 0.9
phi = 0.04
[domain]
dimension = 1
length = 20.0
length_unit = "sigma"
cells = 32
[initial]
kind = "hcs"
[numerics]
variables = "physical"
time_scheme = "fipy_euler"
cfl = 1.5
solver = "lu"
[walls]
x_lo = "thermal"
x_hi = "specular"
T_w = 1.0
gravity = 0.1
[output]
vtk = false
progress = false
"""


def _steady(text, cells, tol=1e-9, **over):
    ov = [f"domain.cells=[{cells}]"] + [f"{k}={v}" for k, v in over.items()]
    sim = build(parse_scene(text, ov))
    assert isinstance(sim, WallSimulation)
    sim.march(tol=tol, max_steps=20000)
    return sim


def _bvp(sim, top):
    sc = sim.scene
    L = sim.grid.lengths[0]
    return steady_profile(L, float(n_from_phi(sc.material.phi)), sc.material.alpha, sc.material.closure_obj, sc.walls.T_w,
                          top=top, gravity=sc.walls.gravity, tol=1e-10, nodes=401)


#: the grid ladder of the convergence test (steady residual 1e-7: far below the discretisation error)
LADDER = (12, 24, 48)


@pytest.fixture(scope="module")
def plates():
    return {N: _steady(PLATES, N, tol=1e-7) for N in LADDER}


@pytest.fixture(scope="module")
def plates_bvp(plates):
    return _bvp(plates[LADDER[0]], "thermal")


def test_implicit_twin_equals_fipy_residual():
    from fipy import DiffusionTerm, ImplicitSourceTerm

    sim = build(parse_scene(PLATES, ["domain.cells=[8]"]))
    rng = np.random.default_rng(1)
    Q = sim.Q.copy()
    Q[0] *= 1 + 0.1 * rng.random(8)
    Q[1] = 0.05 * rng.standard_normal(8) * Q[0]
    Q[2] *= 1 + 0.2 * rng.random(8)
    sim.model.rhs(Q)
    co = sim.model.coefficients()
    t = sim.terms
    t.set_coefficients(co)
    I = sim.model.implicit(Q, co)
    n, U, T = sim.model.primitives(Q)
    t.T.setValue(T)
    t.U[0].setValue(U[0])
    V = sim.grid.cell_volume
    rT = (DiffusionTerm(coeff=t.lam_f, var=t.T) + ImplicitSourceTerm(coeff=t.cT_c, var=t.T)).justResidualVector(var=t.T)
    rU = DiffusionTerm(coeff=t.D[0], var=t.U[0]).justResidualVector(var=t.U[0])
    np.testing.assert_allclose(np.asarray(rT) / V, I[-1], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(np.asarray(rU) / V, I[1], rtol=1e-12, atol=1e-15)


def test_mass_conserved_to_round_off_in_a_closed_2d_box():
    """Every wall type around a 2D box under gravity, from a perturbed state: mass to round-off."""
    text = PLATES.replace("dimension = 1", "dimension = 2").replace('length = 10.0\nlength_unit = "l"', 'length = [12.0, 10.0]\nlength_unit = "sigma"')
    text = text.replace('x_hi = "thermal"', 'x_hi = "specular"\ny_lo = "thermal"\ny_hi = "no_slip"\ngravity = 0.05\ngravity_axis = "y"')
    text = text.replace('solver = "lu"', 'solver = "lu"\ncfl = 0.8').replace("cfl = 1.5\n", "")
    sim = build(parse_scene(text, ["domain.cells=[8, 6]"]))
    rng = np.random.default_rng(3)
    sim.Q[0] *= 1 + 0.2 * rng.random(sim.grid.ncells)
    sim.Q[1:3] = 0.1 * rng.standard_normal((2, sim.grid.ncells)) * sim.Q[0]
    sim.Q[-1] = 1.5 * sim.Q[0] + 0.5 * np.sum(sim.Q[1:3] ** 2, axis=0) / sim.Q[0]
    m0 = float(np.sum(sim.Q[0]))
    for _ in range(30):
        first = sim.model.rhs(sim.Q)
        sim.advance(min(sim.step_limits(cached=sim.model.last_check).values()), first=first)
    assert abs(float(np.sum(sim.Q[0])) - m0) <= 1e-13 * m0
    assert sim.diagnostics()["steady_residual"] > 1e-6  # it did move


def test_heated_plates_energy_balance(plates):
    for N, sim in plates.items():
        b = sim.energy_budget()
        assert b["dissipation"] > 0 and b["gravity_work"] == 0.0
        assert abs(b["wall_heat"] - b["dissipation"]) <= 1e-3 * b["dissipation"], (N, b)
        walls = b["walls"]
        assert walls["x_lo"] == pytest.approx(walls["x_hi"], rel=1e-9)  # the symmetric set-up


def test_heated_plates_match_the_bvp_at_second_order(plates, plates_bvp):
    sol, n_of = plates_bvp
    errs = []
    hs = []
    for N, sim in sorted(plates.items()):
        n, U, T = sim.model.primitives(sim.Q)
        x = sim.grid.centers[0]
        eT = np.max(np.abs(T - sol.sol(x)[0])) / sim.walls.T_w
        en = np.max(np.abs(n / n_of(x) - 1.0))
        errs.append(max(eT, en))
        hs.append(sim.grid.dx[0])
        assert np.max(np.abs(U)) < 1e-6  # at rest (v0 ~ 1.4)
    order = np.polyfit(np.log(hs), np.log(errs), 1)[0]
    assert 1.8 <= order <= 2.3, (errs, order)  # measured 1.94 on 16/32/64 (docs/walls.md)
    assert errs[-1] < 1.5e-4  # measured 4.5e-5 at N = 64
    # the wall heat flux against the BVP's q(0), also at second order
    q_err = [abs(plates[N].energy_budget()["walls"]["x_lo"] / sol.sol(0.0)[1] - 1.0) for N in LADDER]
    assert np.polyfit(np.log(hs), np.log(q_err), 1)[0] > 1.8, q_err
    assert q_err[-1] < 5e-4


def test_steady_state_does_not_depend_on_the_step(plates):
    """A fixed point of the IMEX step is the discrete steady state: another dt, another scheme, same state."""
    ref = plates[LADDER[0]]
    sim = build(parse_scene(PLATES, [f"domain.cells=[{LADDER[0]}]", "numerics.cfl=0.6", "numerics.time_scheme=fipy_imex"]))
    sim.Q = ref.Q.copy()
    for _ in range(5):
        first = sim.model.rhs(sim.Q)
        sim.advance(min(sim.step_limits(cached=sim.model.last_check).values()), first=first)
    # ref is steady to 1e-7 (its transient velocities ~1e-8): the other scheme leaves it there
    np.testing.assert_allclose(sim.Q, ref.Q, rtol=1e-6, atol=1e-7)
    assert sim.steady_residual() < 10 * ref.steady_residual()


def _bed_errors(sim):
    sol, n_of = _bvp(sim, "adiabatic")
    n, U, T = sim.model.primitives(sim.Q)
    x = sim.grid.centers[0]
    rT = T - sol.sol(x)[0]
    rn = n / n_of(x) - 1.0
    return sol, np.max(np.abs(rT)), np.max(np.abs(rn)), np.sqrt(np.mean(rT**2)), np.sqrt(np.mean(rn**2))


def test_heated_bed_under_gravity_matches_the_bvp():
    sim = _steady(BED, 24, tol=1e-7)
    sol, eT, en, _, _ = _bed_errors(sim)
    b = sim.energy_budget()
    assert abs(b["wall_heat"] - b["dissipation"] + b["gravity_work"]) <= 1e-3 * b["dissipation"]
    assert b["walls"]["x_hi"] == 0.0  # the specular lid is adiabatic
    assert b["walls"]["x_lo"] == pytest.approx(sol.sol(0.0)[1], rel=3e-3)  # measured 2.2e-3 (16), 4.9e-4 (32)
    # measured max errors: T 3.4e-3 / 8.3e-4, n 6.3e-3 / 2.3e-3 at N = 16 / 32
    assert eT < 2.5e-3 and en < 5e-3, (eT, en)
    T = sim.model.primitives(sim.Q)[2]
    assert np.argmin(T) not in (0, T.size - 1)  # the temperature minimum of an open vibrated bed


@pytest.mark.slow
def test_heated_bed_grid_convergence():
    """RMS errors against the BVP at a fitted order (the rarefied lid cell converges slower: max norm ~1.4)."""
    hs, e = [], []
    for N in (16, 32, 64):
        sim = _steady(BED, N, tol=1e-8)
        _, _, _, rT, rn = _bed_errors(sim)
        hs.append(sim.grid.dx[0])
        e.append(max(rT, rn))
    order = np.polyfit(np.log(hs), np.log(e), 1)[0]
    assert order > 1.6, (e, order)


@pytest.mark.parametrize("y_walls", ["periodic", "specular"])
def test_2d_box_uniform_along_y_holds_the_1d_state(plates, y_walls):
    """The 1D steady state, copied along a periodic or specular-walled y, is steady in 2D (2D fluxes, corners)."""
    one = plates[LADDER[0]]
    N = LADDER[0]
    text = PLATES.replace("dimension = 1", "dimension = 2").replace("length = 10.0", "length = [10.0, 2.0]")
    text = text.replace('x_hi = "thermal"', f'x_hi = "thermal"\ny_lo = "{y_walls}"\ny_hi = "{y_walls}"')
    sim = build(parse_scene(text, [f"domain.cells=[{N}, 4]"]))
    Q = np.zeros((4, sim.grid.ncells))
    Q[0] = np.tile(one.Q[0], 4)
    Q[1] = np.tile(one.Q[1], 4)
    Q[-1] = np.tile(one.Q[-1], 4)
    sim.Q = Q
    assert sim.steady_residual() < 2 * one.steady_residual() + 1e-12
    b = sim.energy_budget()
    assert b["wall_heat"] == pytest.approx(one.energy_budget()["wall_heat"] * sim.grid.lengths[1], rel=1e-10)


BAD = {
    "wall on a periodic axis": ('x_hi = "thermal"', 'x_hi = "periodic"', "walls.x_lo = 'thermal' puts a wall on axis x, which is also periodic"),
    "wall temperature 0": ("T_w = 1.0", "T_w = 0.0", "walls.T_w = 0.0 is outside the valid range"),
    "wall temperature < 0": ("T_w = 1.0", "T_w = -2.0", "walls.T_w = -2.0 is outside the valid range"),
    "gravity without a floor": ('x_hi = "thermal"\nT_w = 1.0', 'x_hi = "thermal"\nT_w = 1.0\ngravity = 0.1\ngravity_axis = "y"',
                                "walls.gravity = 0.1 along -y has no floor"),
    "wall on an unresolved axis": ('x_hi = "thermal"', 'x_hi = "thermal"\ny_lo = "specular"\ny_hi = "specular"', "axis y is not resolved"),
    "scaled variables": ('variables = "physical"', 'variables = "scaled"', "numerics.variables = 'scaled' with [walls]"),
    "unknown wall kind": ('x_hi = "thermal"', 'x_hi = "sticky"', "walls.x_hi = 'sticky' is not valid"),
}


@pytest.mark.parametrize("name", list(BAD))
def test_bad_wall_input_exit_2_one_line_nothing_written(tmp_path, monkeypatch, capsys, name):
    old, new, fragment = BAD[name]
    assert old in PLATES
    text = PLATES.replace(old, new)
    with pytest.raises(SceneError):
        parse_scene(text)
    case = tmp_path / "case.toml"
    case.write_text(text)
    monkeypatch.chdir(tmp_path)
    before = sorted(p.name for p in tmp_path.iterdir())
    rc = main(["run", str(case), "--out", str(tmp_path / "out"), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_granhydro_run_writes_wall_diagnostics_and_vtk(tmp_path, capsys):
    import csv

    import pyvista

    case = tmp_path / "case.toml"
    case.write_text(PLATES.replace("vtk = false", "vtk = true\ndiagnostics_every = 5"))
    out = tmp_path / "out"
    rc = main(["run", str(case), "--out", str(out), "--no-progress", "domain.cells=[12]", "stop.max_steps=10"])
    assert rc == 0, capsys.readouterr().err
    rows = list(csv.DictReader(line for line in open(out / "diagnostics.csv") if not line.startswith("#")))
    for col in ("wall_heat_flux", "dissipation", "energy_imbalance", "wall_heat_x_lo", "steady_residual", "mass"):
        assert col in rows[-1]
    assert float(rows[-1]["mass"]) == pytest.approx(float(rows[0]["mass"]), rel=1e-13)
    vtr = sorted(out.glob("*.vtr"))
    grid = pyvista.read(vtr[-1])
    assert grid.n_cells == 12 and "T" in grid.cell_data
    # a wall run is not a freely cooling gas: no HCS cooling rate or Haff time in its metadata
    from granhydro.output import read_csv

    _, meta = read_csv(out / "diagnostics.csv")
    assert "zeta_star" not in meta and "t0_haff" not in meta and "nu0" in meta
    assert "zeta_star" not in grid.field_data and "t0_haff" not in grid.field_data
    # restart continues the same run
    rc = main(["run", "--restart", "--out", str(out), "--no-progress"])
    assert rc == 0, capsys.readouterr().err


def test_compare_refuses_the_kinetic_level_on_a_wall_scene_and_simulation_builds_the_wall_solver(tmp_path, capsys):
    # compare runs wall scenes (hydro and DSMC, tests/test_walls_jump.py); the kinetic level has no walls
    case = tmp_path / "case.toml"
    case.write_text(PLATES)
    rc = main(["compare", str(case), "--kinetic", "--out", str(tmp_path / "cmp"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "--kinetic" in err[0]
    assert not (tmp_path / "cmp").exists()
    from granhydro.solver import Simulation

    assert type(Simulation(parse_scene(PLATES))) is WallSimulation  # never the periodic solver


def test_kinetic_level_refuses_a_wall_scene(tmp_path, capsys):
    case = tmp_path / "case.toml"
    case.write_text(PLATES)
    rc = main(["run", str(case), "model.level=kinetic", "--out", str(tmp_path / "k"), "--no-progress"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "[walls]" in err[0] and "model.level" in err[0]
    assert not (tmp_path / "k").exists()


@pytest.mark.parametrize("name", ["heated_plates_1d.toml", "vibrated_bed_1d.toml", "heated_bed_2d.toml"])
def test_packaged_wall_cases_load_and_document_themselves(name):
    from granhydro.scene import packaged_case, scene_to_toml

    text = packaged_case(name)
    assert text.startswith("#") and "Nondimensionalization" in text and "Shows" in text
    sc = parse_scene(text)
    assert sc.walls is not None and isinstance(build(sc), WallSimulation)
    again = parse_scene(scene_to_toml(sc))
    assert again == sc and again.walls == sc.walls  # the resolved TOML round-trips, [walls] included
