"""The hydro run's writers: resolved case, diagnostics CSV, VTK series, checkpoints (granhydro.output).

Writers only read the simulation.  Layout of the output folder (see docs/output.md):
``case.toml`` (the resolved scene), ``run.json``, ``diagnostics.csv``, ``fields_*.vtr`` +
``fields.pvd``, the in-run cluster statistics (``structure_factor.csv``, ``clusters.csv``,
``clusters_linear.csv``, ``clusters.png``: ``output.structure_factor``, docs/clusters.md), ``checkpoints/checkpoint_*.npz`` (the last good state, always at a stop; also
every ``output.checkpoint_every`` steps and every ``output.checkpoint_wall`` wall-clock seconds).
The run loop (:class:`granhydro.run.RunLoop`) drives them through :class:`granhydro.run.RunOutput`.
"""
from __future__ import annotations

from pathlib import Path

from ..output import CheckpointWriter, DiagnosticsWriter, Schedule, Writers, prepare_outdir, run_metadata
from ..run.loop import RunOutput


class RunWriter(RunOutput):
    def __init__(self, sim, out, force: bool = True, restart: bool = False):
        self.sim = sim
        out = Path(out)
        self.case_text = sim.resolved_toml()
        prepare_outdir(out, code="granhydro", case_text=self.case_text, force=force, restart=restart)
        o = sim.scene.output
        meta = self.meta()
        ws = [DiagnosticsWriter(out / "diagnostics.csv", Schedule(every_steps=o.diagnostics_every), meta=meta)]
        if o.vtk:
            sched = Schedule(every_scaled_time=o.snapshot_interval) if o.snapshot_interval > 0 else Schedule()
            from ..output.xdmf import series_writer

            ws.append(series_writer(o.format, out, sched))
        ws.append(CheckpointWriter(out, Schedule(every_steps=o.checkpoint_every, at_start=False)
                                   if o.checkpoint_every else None, state=self.state,
                                   every_wall=getattr(o, "checkpoint_wall", 0.0) or None))
        self.cluster_writer = None
        from ..analysis.cluster_writer import ClusterStatsWriter, enabled

        if enabled(sim.scene) and hasattr(sim, "box") and sim.box.dimension:  # S(k, s), L(s) (docs/clusters.md)
            # after the checkpoint writer: its plot at a stop comes after the last good state is safe
            self.cluster_writer = ClusterStatsWriter(sim, out, o.structure_factor_interval, meta)
            ws.append(self.cluster_writer)
        super().__init__(sim, Writers(ws), out, restart=restart)

    def meta(self):
        from ..output import cools_freely
        from .initial import linear_rate

        s = self.sim
        rate = linear_rate(s)
        extra = {} if rate is None else {"mode_growth_rate": rate, "mode_growth_rate_source": "granhydro.stability.LinearHCS"}
        free = cools_freely(s.scene)
        if free:
            extra["time_unit"] = "time: physical t (code units); scaled_time: s with ds = nu_H dt"
        else:  # walls or a drive: the clock runs at the fixed rate nu_0 (FixedClock), T_H is the constant T0
            extra["time_unit"] = "time: physical t (code units); scaled_time: s = nu_0 t, nu_0 = nu(<n>, T0)"
            extra["T_H_column"] = "T0, the fixed reference temperature of this scene's clock (not a cooling HCS)"
        return run_metadata(s.alpha, s.scene.material.phi, s.closure, T0=s.T_ref, transport=s.transport,
                            hcs_cooling=free, variables=s.scene.numerics.variables.value, cells=s.box.ncells,
                            box_sigma=" x ".join(f"{L:.6g}" for L in s.box.lengths) or "homogeneous", **extra)

    def state(self):
        meta = {"code": "granhydro", "case_text": self.case_text}
        return self.sim.state_arrays(), meta

    def clock(self):
        return self.sim.clock()
