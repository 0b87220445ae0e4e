"""The compiled right-hand side (numerics.kernel = "numba") equals the numpy path (Model.rhs).

After 100 SSP-RK3 steps on the 2D and 3D cluster scenes (kinetic-model and Enskog transport: the
specialised central kernels), and for every option the numpy path has
(convection central/upwind/muscl, Rhie-Chow on/off, scaled/physical variables, 1D/2D/3D, the
boltzmann closure, alpha = 1, a dense closure; 40 steps; the homogeneous scene keeps the numpy model), the states agree to 1e-12 relative (per
conservative variable, against its largest magnitude).  The per-cell coefficient function is held
equal to granhydro.closures.transport.
"""
import math

import numpy as np
import pytest

pytest.importorskip("numba")

from granhydro.closures import get_closure, phi_from_n, transport  # noqa: E402
from granhydro.scene import SceneError, load_scene  # noqa: E402
from granhydro.solver import build  # noqa: E402
from granhydro.solver import kernels  # noqa: E402
from hydro_steps import steps as _steps  # noqa: E402

TOL = 1e-12


def _pair(case, overrides):
    sims = [build(load_scene(case, overrides + [f"numerics.kernel={k}", "output.progress=false"])) for k in ("numpy", "numba")]
    assert type(sims[0].model).__name__ == "Model" and type(sims[1].model).__name__ == "CompiledModel"
    return sims


def _rel(a, b):
    return float(np.max(np.abs(a - b) / np.max(np.abs(a), axis=1, keepdims=True)))


@pytest.mark.parametrize("case, overrides", [
    ("cluster_2d.toml", ["domain.cells=32", "domain.length=2", "initial.amplitude=0.1", "initial.cutoff=4"]),
    ("cluster_3d.toml", ["domain.cells=12", "domain.length=1", "initial.amplitude=0.1"]),
    # the Enskog set (Garzo-Dufty): its first-order cooling -3/2 n T zeta_U div U is in the compiled path too
    # (its kernels are compiled per process, not cached: ~1 min each on a loaded machine, so 3D is `slow`)
    ("cluster_2d.toml", ["domain.cells=24", "domain.length=2", "initial.amplitude=0.1", "initial.cutoff=4", "material.transport=enskog"]),
    pytest.param("cluster_3d.toml", ["domain.cells=10", "domain.length=1", "initial.amplitude=0.1", "material.transport=enskog"],
                 marks=pytest.mark.slow),
])
def test_compiled_rhs_equals_numpy_after_100_steps_on_the_cluster_scenes(case, overrides):
    a, b = _pair(case, overrides)
    la, lb = _steps(a, 100), _steps(b, 100)
    assert a.time == pytest.approx(b.time, rel=TOL)
    assert _rel(a.Q, b.Q) < TOL
    assert a.collisions == pytest.approx(b.collisions, rel=TOL)
    for k in la:
        assert la[k] == pytest.approx(lb[k], rel=TOL)
    assert np.std(a.Q[0]) / np.mean(a.Q[0]) > 1e-3  # the state is far from uniform (a real test of the fluxes)


OPTIONS = [
    ("cluster_2d.toml", ["numerics.convection=upwind"]),
    ("cluster_2d.toml", ["numerics.convection=muscl"]),
    ("cluster_2d.toml", ["numerics.rhie_chow=0"]),
    ("cluster_2d.toml", ["numerics.variables=physical"]),
    ("cluster_2d.toml", ["material.closure=boltzmann", "material.phi=0.02"]),
    ("cluster_2d.toml", ["material.alpha=1.0", "domain.length_unit=l", "domain.length=24"]),
    ("cluster_2d.toml", ["material.closure=torquato", "material.phi=0.3"]),
    ("cluster_2d.toml", ["numerics.time_scheme=ssprk2", "numerics.cfl=0.2"]),
    ("cluster_3d.toml", ["numerics.convection=muscl", "domain.cells=8", "domain.length=1"]),
    ("shear_mode_1d.toml", ["domain.cells=24"]),
    ("heat_mode_1d.toml", ["domain.cells=24", "numerics.convection=muscl"]),
    # zeta_U div U in the generic kernel (compiled per process: slow)
    pytest.param("heat_mode_1d.toml", ["domain.cells=24", "material.transport=enskog"], marks=pytest.mark.slow),
]


@pytest.mark.parametrize("case, overrides", OPTIONS)
def test_compiled_rhs_equals_numpy_for_every_option(case, overrides):
    base = ["domain.cells=16", "domain.length=1.5", "initial.amplitude=0.1", "initial.cutoff=3"] if "cluster_2d" in case else []
    a, b = _pair(case, base + overrides)
    _steps(a, 40)
    _steps(b, 40)
    assert _rel(a.Q, b.Q) < TOL
    assert a.collisions == pytest.approx(b.collisions, rel=TOL)


@pytest.mark.parametrize("closure", ["carnahan_starling", "torquato", "ma_ahmadi", "boltzmann"])
@pytest.mark.parametrize("alpha", [0.5, 0.9, 1.0])
def test_compiled_coefficient_function_equals_closures_transport(closure, alpha):
    """The kernel's bound function is numba.njit(set.arith): equal to the plain function closures.transport calls."""
    from granhydro.solver import _kernels_nb as K

    cl = get_closure(closure)
    rng = np.random.default_rng(3)
    n = rng.uniform(1e-3, 6 / math.pi * cl.phi_max, 40)
    T = rng.uniform(1e-3, 10.0, 40)
    tr = transport(n, T, alpha, cl)
    chi, g = cl.chi(phi_from_n(n)), cl.dlnchi_dlnphi(phi_from_n(n))
    tf = 1.0 if cl.collisional_transfer else 0.0
    got = np.array([K.arith(float(n[i]), float(T[i]), alpha, float(chi[i]), float(g[i]), tf) for i in range(n.size)]).T
    for name, col in zip(("p", "zeta", "nu", "eta", "kappa", "lam", "mu"), got):
        np.testing.assert_allclose(col, getattr(tr, name), rtol=1e-14, atol=1e-300, err_msg=name)


def test_compiled_path_stops_with_the_same_state_error():
    """An invalid state gets Model.check's message (field, cell, value) on both paths."""
    a, b = _pair("cluster_2d.toml", ["domain.cells=16"])
    Q = a.Q.copy()
    Q[-1, 37] = -1.0
    msgs = []
    for s in (a, b):
        with pytest.raises(FloatingPointError) as e:
            s.model.rhs(Q)
        msgs.append(str(e.value))
    assert msgs[0] == msgs[1] and "T = " in msgs[0] and "cell 37" in msgs[0]


def test_kernel_key_is_validated_and_numba_required_when_asked(monkeypatch):
    with pytest.raises(SceneError, match="numerics.kernel"):
        load_scene("cluster_2d.toml", ["numerics.kernel=fortran"])
    monkeypatch.setattr(kernels, "_numba", None)
    monkeypatch.setattr(kernels, "_import_error", ImportError("no numba here"))
    assert kernels.resolve("auto") == "numpy"
    with pytest.raises(SceneError, match="numerics.kernel = 'numba' needs numba"):
        build(load_scene("cluster_2d.toml", ["domain.cells=16", "numerics.kernel=numba"]))
    assert type(build(load_scene("cluster_2d.toml", ["domain.cells=16"])).model).__name__ == "Model"


def test_homogeneous_and_implicit_runs_keep_the_numpy_model():
    """The homogeneous ODE (and models wrapping it, e.g. the driven USF) and the FiPy IMEX path read Model.last_check."""
    assert type(build(load_scene("hcs.toml", ["numerics.kernel=numba"])).model).__name__ == "Model"
    sim = build(load_scene("shear_mode_1d.toml", ["numerics.kernel=numba", "numerics.time_scheme=fipy_imex"]))
    assert type(sim.model).__name__ == "Model"


def test_the_zeta_u_term_of_the_compiled_path_is_not_negligible():
    """The Enskog equality test above checks a term that matters: without -3/2 n T zeta_U div U the energy
    tendency of the compiled kernel changes far beyond the 1e-12 tolerance."""
    sim = build(load_scene("cluster_2d.toml", ["domain.cells=24", "domain.length=2", "initial.amplitude=0.1",
                                               "material.transport=enskog", "numerics.kernel=numba", "output.progress=false"]))
    m = sim.model
    assert type(m).__name__ == "CompiledModel" and m._has_zu
    with_zu, _ = m.rhs(sim.Q)
    m._has_zu = False
    without, _ = m.rhs(sim.Q)
    rel = np.max(np.abs(with_zu[-1] - without[-1])) / np.max(np.abs(with_zu[-1]))
    assert rel > 1e-6
    assert np.array_equal(with_zu[:-1], without[:-1])


@pytest.mark.parametrize("case, cells", [("cluster_2d.toml", 33), ("cluster_2d.toml", 4), ("cluster_3d.toml", 7)])
def test_central_kernel_blocks_give_the_same_rhs_for_any_thread_count(case, cells):
    """The central kernels cut the grid into one block of planes per thread, each recomputing its halo
    planes: one and two threads (uneven blocks at 33 and 7 planes, blocks of two planes at 4) give the
    same right-hand side and step limits bit for bit, equal to Model.rhs to round-off."""
    import numba

    from granhydro.solver.model import Model

    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("needs two numba threads")
    sim = build(load_scene(case, [f"domain.cells={cells}", "initial.amplitude=0.1", "numerics.kernel=numba", "output.progress=false"]))
    m = sim.model
    assert m._central is not None
    ref, ref_rate = Model.rhs(m, sim.Q)
    got = []
    before = numba.get_num_threads()
    try:
        for nt in (1, 2):
            numba.set_num_threads(nt)
            dQ, rate = m.rhs(sim.Q)
            got.append((dQ, rate, m.last_check.lim.copy(), len(m._blocks()[0]) - 1))
    finally:
        numba.set_num_threads(before)
    assert [g[3] for g in got] == [1, 2]  # the block counts
    assert np.array_equal(got[0][0], got[1][0]) and got[0][1] == got[1][1] and np.array_equal(got[0][2], got[1][2])
    assert _rel(got[0][0], ref) < 1e-13
    assert got[0][1] == pytest.approx(ref_rate, rel=1e-13)


def test_the_stage_scan_finds_the_cells_the_positivity_check_finds():
    """CompiledModel.untroubled (from the stage update's scan) says 'no troubled cell' exactly when
    PositivityLimiter.troubled finds none: a smooth stage, a cold cell, a nearly empty cell, a NaN."""
    from granhydro.solver.positivity import EPS

    sim = build(load_scene("cluster_2d.toml", ["domain.cells=16", "numerics.kernel=numba", "output.progress=false"]))
    m, lim = sim.model, sim.limiter
    dQ, _ = m.rhs(sim.Q)
    zero = np.zeros_like(dQ)
    n0 = float(np.mean(sim.Q[0]))
    cases = {"smooth": None}
    for name in ("cold", "empty", "nan"):
        cases[name] = name
    for name, spoil in cases.items():
        Q = sim.Q.copy()
        if spoil == "cold":  # internal energy 1e-9 of the mean temperature's
            Q[-1, 37] = 0.5 * np.sum(Q[1:-1, 37] ** 2) / Q[0, 37] + 1.5 * Q[0, 37] * 1e-9 * np.mean(m.primitives(sim.Q)[2])
        elif spoil == "empty":
            Q[:, 50] *= 1e-9 * n0 / Q[0, 50]
        elif spoil == "nan":
            Q[1, 3] = np.nan
        Qs = m.combine(Q, Q, zero, 0.0, 1.0, 0.0)  # the stage Q itself, through the compiled update and its scan
        assert np.array_equal(Qs, Q, equal_nan=True)
        assert m.untroubled(Qs, lim.n_floor, EPS) == (not lim.troubled(Qs).any()) == (spoil is None), name
    # a stage that is not the last combine output is never declared untroubled from a stale scan
    assert not m.untroubled(sim.Q.copy(), lim.n_floor, EPS)


def _whole_and_loop(cells, overrides=()):
    """Two compiled simulations of the same 2D cluster scene: the whole-step kernel (CompiledModel.ssp_step)
    and the stage loop on the central kernel (the path before it)."""
    ov = [f"domain.cells={cells}", "domain.length=2", "initial.amplitude=0.1", "initial.cutoff=4", "numerics.kernel=numba",
          "output.progress=false", *overrides]
    whole, loop = (build(load_scene("cluster_2d.toml", ov)) for _ in range(2))
    assert whole.model._step is not None
    loop.model.ssp_step = None
    return whole, loop


@pytest.mark.parametrize("scheme", ["ssprk3", "ssprk2", "euler"])
@pytest.mark.parametrize("blocks", [1, 2, 3])
def test_whole_step_kernel_equals_the_stage_loop_bit_for_bit(scheme, blocks):
    """The 2D whole-step kernel (every stage in one parallel region, each block recomputing HALO more rows
    per later stage) gives the stage loop's state bit for bit and its collision clock to round-off, with
    the run loop's first evaluation and without (Simulation.advance alone), for 1-3 blocks (48 rows: 16 each, set; the default blocks have at least STEP_BLOCK_ROWS = 32)."""
    whole, loop = _whole_and_loop(48, [f"numerics.time_scheme={scheme}"])
    whole.model._step_nb = blocks
    Q0 = whole.Q.copy()
    dt = min(whole.step_limits().values())
    assert whole.model.ssp_step(Q0, dt, whole.stages) is not None  # the kernel does the step (no fallback)
    assert len(whole.model._step_blocks(len(whole.stages))[0]) - 1 == blocks
    _steps(whole, 15)
    _steps(loop, 15)
    for _ in range(3):  # advance without a first evaluation (the benchmark's step)
        whole.advance(dt)
        loop.advance(dt)
    assert np.array_equal(whole.Q, loop.Q)
    assert whole.collisions == pytest.approx(loop.collisions, rel=1e-14)
    assert whole.step == loop.step and whole.time == loop.time
    assert not np.array_equal(whole.Q, Q0)


def test_whole_step_kernel_hands_trouble_to_the_stage_loop():
    """A stage the positivity limiter would look at, or an invalid state, is the stage loop's: ssp_step
    returns None (nothing kept), and the step then raises the stage loop's state error."""
    from granhydro.solver.model import StateError

    whole, loop = _whole_and_loop(32)
    m = whole.model
    dt = min(whole.step_limits().values())
    Q0 = whole.Q.copy()
    from granhydro.solver.kernels import STEP_SKIP

    assert m.ssp_step(Q0, dt, whole.stages, crit=(0.0, 1e-8)) is not None
    bad = Q0.copy()
    bad[-1, 100] = -1.0
    for crit, Q in (((2.0 * float(np.max(Q0[0])), 1e-8), Q0), ((0.0, 1.0), Q0), (None, bad)):
        # every cell below the n floor, every cell below its T floor, an invalid state; then the stage loop's turn
        m._step_skip = 0
        assert m.ssp_step(Q, dt, whole.stages, crit=crit) is None
        assert m._step_skip == STEP_SKIP
        for _ in range(STEP_SKIP):
            assert m.ssp_step(Q0, dt, whole.stages) is None
        assert m.ssp_step(Q0, dt, whole.stages) is not None
    msgs = []
    for s in (whole, loop):
        s.Q = bad.copy()
        with pytest.raises(StateError) as e:
            s.advance(dt)
        msgs.append(str(e.value))
    assert msgs[0] == msgs[1] and "cell 100" in msgs[0]


def test_compile_note_names_the_first_compile_and_only_it(monkeypatch):
    """`granhydro run` tells the user before a first run compiles the kernels (no note once they are cached)."""
    from granhydro.solver import kernels

    assert kernels.compile_note("numpy") is None
    from granhydro import numba_cache
    from granhydro.solver import _kernels_nb as K

    assert numba_cache.in_disk_cache(K.central2) in (True, False)  # the numba internals it reads exist
    monkeypatch.setattr(numba_cache, "in_disk_cache", lambda k: False)  # a fresh install: no kernel compiled yet
    note = kernels.compile_note("numba")
    assert note is not None and "compiling the hydro kernels" in note and "cached" in note
    monkeypatch.setattr(numba_cache, "in_disk_cache", lambda k: k is K.central2)  # a 2D user: no note for the 3D kernel
    assert kernels.compile_note("numba") is None
