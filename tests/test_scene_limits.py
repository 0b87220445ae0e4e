"""Non-finite and degenerate values are refused at load; the step rule uses the clock of the state."""
import pytest

from granhydro.cli import main
from granhydro.scene import SceneError, load_scene
from granhydro.solver import Simulation, build


@pytest.mark.parametrize(
    "override,needle",
    [
        ("domain.length=inf", "domain.length[0] = inf must be finite"),
        ("domain.length=1e-300", "outside the valid range 1e-06 sigma <= dx"),
        ("material.T0=1e300", "material.T0 = 1e+300 is outside the valid range"),
        ("material.T0=inf", "material.T0 = inf must be finite"),
        ("output.snapshot_interval=inf", "output.snapshot_interval = inf must be finite"),
        ("dsmc.window=inf", "dsmc.window = inf must be finite"),
        ("initial.amplitude=nan", "initial.amplitude = nan"),
    ],
)
def test_non_finite_values_exit_2_and_write_nothing(override, needle, tmp_path, capsys):
    out = tmp_path / "run"
    cmd = "dsmc" if override.startswith("dsmc.") else "granhydro"
    if cmd == "dsmc":
        from dsmc.cli import main as dmain

        rc = dmain(["run", "cases/shear_mode_1d.toml", override, "--out", str(out)])
    else:
        rc = main(["run", "cases/cluster_2d.toml", override, "--out", str(out), "--no-progress"])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and err.count("\n") == 1
    assert not out.exists()


def test_no_limit_keys_still_take_inf():
    sc = load_scene("cases/hcs.toml", ["stop.wall_time=inf", "stop.collisions=inf", "numerics.dt_max=inf"])
    assert sc.stop.wall_time == float("inf")
    with pytest.raises(SceneError, match="must be finite"):
        load_scene("cases/hcs.toml", ["stop.max_phi=inf"])


def test_restart_of_a_physical_variables_run_passes_the_step_rule():
    """Late in a physical-variables run nu_H(t) < nu_0: the step rule must use the current clock."""
    sc = load_scene("cases/heat_mode_1d.toml", ["numerics.variables='physical'", "stop.scaled_time=60"])
    sim = build(sc)
    sim.run(progress=False)
    again = Simulation.from_state(sc, sim.state_arrays())  # raised "linearly unstable" before the fix
    assert again.scaled_time == pytest.approx(60.0, rel=1e-3) and again.step == sim.step
