"""The FiPy implicit path (``numerics.time_scheme = "fipy_imex"``, granhydro/solver/fipy_terms.py).

Against linear theory (shear 1 %, heat mode 2 %, as for the explicit scheme), Haff's law with the
fitted order of the time scheme, conservation in a 2D noise run as a function of the linear-solver
tolerance, the sweeps converging to the exact stage solution, and the solver suite (FiPy's SciPy
classes, never PETSc).
"""
import math
import sys
import types

import numpy as np
import pytest

from granhydro.cli import main
from granhydro.closures import transport
from granhydro.hcs import HCS
from granhydro.scene import SceneError, load_scene
from granhydro.solver import Simulation, build
from granhydro.solver.fipy_terms import implicit_tendency
from granhydro.solver.initial import longitudinal_mode

FIPY = "numerics.time_scheme=fipy_imex"


def _rate(sim):
    h = sim.history_columns()
    s, a = np.asarray(h["scaled_time"]), np.asarray(h["mode_amplitude"])
    return np.polyfit(s, np.log(a), 1)[0]


@pytest.mark.parametrize("length,s_end", [(2.0, 40.0), (0.5, 15.0)])  # k = k_perp/2 (grows), 2 k_perp (decays)
def test_fipy_shear_mode_rate_matches_eigenvalue(length, s_end):
    sc = load_scene("shear_mode_1d.toml", [f"domain.length={length}", FIPY, f"stop.scaled_time={s_end}"])
    sim = build(sc)
    assert sim.imex is not None and sim.order == 2
    sim.run(progress=False)
    lin = sim.scene.linear()
    lam = float(lin.shear(2 * math.pi / sim.box.lengths[0] * lin.l))
    assert (lam > 0) == (length > 1)
    assert _rate(sim) == pytest.approx(lam, rel=0.01), (_rate(sim), lam)
    # the step is the explicit parts' CFL only: no diffusion limit (at 2 k_perp the explicit
    # scheme is diffusion-limited, and the implicit step is several times larger)
    assert set(sim.step_limits()) == {"cfl"}
    explicit = build(load_scene("shear_mode_1d.toml", [f"domain.length={length}"])).step_limits()
    if length < 1:
        assert explicit["diffusion"] < explicit["cfl"] and min(sim.step_limits().values()) > 3 * min(explicit.values())


def test_fipy_heat_mode_rate_matches_eigenvalue():
    sim = build(load_scene("heat_mode_1d.toml", [FIPY]))
    sim.run(progress=False)
    lam, _, _ = longitudinal_mode(sim)
    assert lam.real > 0
    assert _rate(sim) == pytest.approx(lam.real, rel=0.02)


def _haff_error(collision_dt, scheme):
    sc = load_scene("hcs.toml", [f"numerics.collision_dt={collision_dt}", f"numerics.time_scheme={scheme}", "stop.scaled_time=20"])
    sim = build(sc)
    sim.run(progress=False)
    h = HCS(sc.material.alpha, sc.material.phi, sc.material.T0)
    return abs(sim.diagnostics()["mean_T"] / float(h.temperature(sim.physical_time)) - 1)


@pytest.mark.parametrize("scheme,order", [("fipy_imex", 2), ("fipy_euler", 1)])
def test_fipy_haff_error_falls_at_the_scheme_order(scheme, order):
    """Homogeneous cooling: ImplicitSourceTerm (Newton-linearized cooling), fitted order of the IMEX scheme."""
    steps = np.array([1.6, 0.8, 0.4])
    err = np.array([_haff_error(c, scheme) for c in steps])
    slope = np.polyfit(np.log(steps), np.log(err), 1)[0]
    assert order - 0.3 < slope < order + 0.3, (slope, err)
    if order == 2:
        assert err[-1] < 2e-4  # ARS(2,2,2) at 0.4 mean free times


def _noise_run(solver, tolerance=None, steps=12):
    ov = ["domain.cells=16", "domain.length=1", f"stop.max_steps={steps}", "output.diagnostics_every=1", "initial.amplitude=0.05",
          "initial.cutoff=3", 'initial.fields=["u", "rho", "theta"]', FIPY, f"numerics.solver={solver}"]
    if tolerance is not None:
        ov.append(f"numerics.tolerance={tolerance}")
    sim = build(load_scene("cluster_2d.toml", ov))
    sim.run(progress=False)
    h = {k: np.asarray(v) for k, v in sim.history_columns().items()}
    N = h["mass"][0]
    v0 = np.sqrt(2 * h["T_H"])
    mom = max(float(np.max(np.abs(h[c]) / (N * v0))) for c in ("momentum_x", "momentum_y", "momentum_z"))
    return mom, float(np.max(np.abs(h["mass"] / N - 1))), sim


def test_fipy_momentum_error_follows_the_solver_tolerance():
    default = load_scene("cluster_2d.toml").numerics
    errs = {}
    for tol in (1e-6, 1e-8, default.tolerance):
        mom, mass, sim = _noise_run(default.solver.value, tol)
        errs[tol] = mom
        assert mass < 1e-12
    assert errs[default.tolerance] < 1e-10, errs
    tols = np.array(sorted(errs, reverse=True))
    e = np.array([errs[t] for t in tols])
    assert np.all(np.diff(e) < 0), errs  # shrinks with the tolerance
    assert np.polyfit(np.log(tols), np.log(e), 1)[0] > 0.5, errs
    mom, mass, sim = _noise_run("lu")  # direct solver: round-off
    assert mom < 1e-13 and mass < 1e-12, (mom, mass)
    assert sim.history_columns()["max_n"][-1] != sim.history_columns()["max_n"][0]  # the fields moved


def test_sweeps_converge_to_the_stage_solution():
    """Repeated sweeps solve Y = B + g dt I(Y) exactly: FiPy's terms are the numpy discretization of model.py."""
    sc = load_scene("cluster_2d.toml", ["domain.cells=8", "domain.length=1", "initial.amplitude=0.1", "initial.cutoff=2",
                                        'initial.fields=["u", "rho", "theta"]', FIPY, "numerics.solver=lu", "numerics.tolerance=1e-14"])
    sim = build(sc)
    m, terms = sim.model, sim.imex.terms
    E, _ = sim.imex.explicit(sim.Q)
    dt = 3.0 * min(sim.step_limits().values())
    B = sim.Q + dt * E
    res = []
    for k in (1, 2, 4, 8, 14):
        Y = terms.stage(B, sim.Q, dt, k)
        n, U, T = m.primitives(Y)
        Im, IE = implicit_tendency(m, n, U, T, transport(n, T, m.alpha, m.closure))
        I = np.vstack([np.zeros_like(n), Im, IE])
        res.append(float(np.max(np.abs(Y - B - dt * I) / np.abs(Y).max(axis=1, keepdims=True))))
    assert all(b < a for a, b in zip(res, res[1:])), res
    assert res[-1] < 1e-12, res


def test_solver_is_fipy_scipy_even_if_petsc_is_importable(monkeypatch):
    """The solver class comes from fipy.solvers.scipy, whatever FiPy's default suite or FIPY_SOLVERS say."""
    import fipy.solvers
    from fipy.matrices.scipyMatrix import _ScipyMeshMatrix
    from fipy.solvers.scipy import LinearBicgstabSolver, LinearLUSolver
    from fipy.solvers.scipy.scipySolver import ScipySolver

    class FakePETScSolver:  # what FiPy would hand out if it had picked PETSc
        def __init__(self, *a, **k):
            raise AssertionError("FiPy's default (PETSc) solver was used")

    monkeypatch.setitem(sys.modules, "petsc4py", types.ModuleType("petsc4py"))
    monkeypatch.setenv("FIPY_SOLVERS", "petsc")
    for name in ("DefaultSolver", "DefaultAsymmetricSolver", "GeneralSolver"):
        monkeypatch.setattr(fipy.solvers, name, FakePETScSolver, raising=False)
    monkeypatch.setattr(fipy.solvers, "solver_suite", "petsc", raising=False)
    for solver, cls in (("bicgstab", LinearBicgstabSolver), ("lu", LinearLUSolver)):
        sim = build(load_scene("heat_mode_1d.toml", [FIPY, f"numerics.solver={solver}", "stop.max_steps=2"]))
        sim.run(progress=False)
        s = sim.imex.solver
        assert isinstance(s, cls) and isinstance(s, ScipySolver) and type(s).__module__ == "granhydro.solver.fipy_terms"
        assert s.solves == 2 * 2 * 2 * 2  # steps x stages x sweeps x (U_x, T)
        assert isinstance(s.matrix, _ScipyMeshMatrix)


def test_fipy_numerics_keys_are_validated():
    with pytest.raises(SceneError, match=r"numerics.solver = 'petsc' is not valid; valid values: lu, bicgstab, gmres, cg, cgs"):
        load_scene("heat_mode_1d.toml", ["numerics.solver=petsc"])
    with pytest.raises(SceneError, match=r"numerics.tolerance = 0.0 is outside the valid range 0.0 < value <= 0.001"):
        load_scene("heat_mode_1d.toml", ["numerics.tolerance=0"])
    with pytest.raises(SceneError, match=r"numerics.sweeps = 0 is outside the valid range 1 <= value <= 50"):
        load_scene("heat_mode_1d.toml", ["numerics.sweeps=0"])


def test_fipy_restart_is_bitwise():
    sc = load_scene("default_cluster_2d.toml", ["domain.cells=8", "stop.max_steps=3", FIPY])
    a = build(sc)
    a.run(progress=False)
    b = Simulation.from_state(sc, {k: np.copy(v) for k, v in a.state_arrays().items()})
    a.run(progress=False)
    b.run(progress=False)
    assert a.step == b.step == 6 and np.array_equal(a.Q, b.Q) and a.collisions == b.collisions


def test_cli_selects_the_fipy_scheme(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["run", "heat_mode_1d.toml", "--out", str(out), "--no-progress", FIPY, "numerics.solver=lu", "stop.scaled_time=3"]) == 0
    assert "cell-steps/s" in capsys.readouterr().out
    sc = load_scene(out / "case.toml")
    assert sc.numerics.time_scheme.value == "fipy_imex" and sc.numerics.solver.value == "lu"
