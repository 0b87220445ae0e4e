"""The homogeneous cooling state as the 0D scene of the DSMC engine (:class:`dsmc.engine.SceneDSMC`).

There is one DSMC engine.  ``dsmc hcs`` builds a ``domain.dimension = 0`` scene from
:class:`HCSConfig` (:meth:`HCSConfig.scene`), steps the engine on the shared run loop
(:class:`granhydro.run.RunLoop`) and takes the HCS samples as an updater of that loop
(:class:`HCSSampling`, every ``sample_every`` collisions per particle; read-only on the
particles).  The state of a run (the engine's checkpoint arrays plus the samples, which the
statistics need) is one checkpoint of granhydro's format (:meth:`HCSRun.state`), so ``dsmc hcs
--restart DIR`` continues a run bit for bit like ``dsmc run --restart DIR``.

Code units ``m = sigma = k_B = 1``; physical time in units of ``sigma sqrt(m / T0)``, ``T0 = 1``.
The engine's homogeneous clock (``step`` Enskog collisions per particle per step at the measured
temperature) and its exact rescaling of the internal velocities (so ``ln T`` stays finite however
far the gas cools) are documented in :mod:`dsmc.engine`.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import numpy as np

from granhydro.closures import check_alpha, get_closure, n_from_phi

from .setup import Init
from .stats import maxwell_tail

__all__ = ["Init", "HCSConfig", "Sample", "HCSSampling", "HCSRun", "DEFAULT_STEP", "TAIL_C", "SPEED_BINS",
           "CODE", "SAMPLE_COLUMNS"]

#: Default time step in nominal collisions per particle per step: no step bias resolved in the homogeneous
#: gas at +-0.2 %, where step 0.5-1 is about 2x cheaper (docs/accuracy.md, "DSMC time step").
DEFAULT_STEP = 0.1
#: Tail threshold in units of v0 = sqrt(2T): the paper's "v >= 3 v0".
TAIL_C = 3.0
#: Edges of the scaled-speed histogram c = |V| / v0.
SPEED_BINS = np.linspace(0.0, 5.0, 101)
MAXWELL_TAIL = float(maxwell_tail(TAIL_C))
#: The ``code`` of a ``dsmc hcs`` run folder and its checkpoints.
CODE = "dsmc hcs"
#: The scalar columns of a :class:`Sample` (the checkpoint array ``hcs_samples`` in this order).
SAMPLE_COLUMNS = ("collisions_per_particle", "time", "log_T", "a2", "tail", "d_log_T", "d_collisions",
                  "expected_collisions")


@dataclass(frozen=True)
class HCSConfig:
    """Parameters of a homogeneous DSMC run (validated on construction).

    alpha : restitution coefficient, 0 < alpha <= 1.
    phi : solid fraction (sets chi and the time unit; statistics per collision do not depend on it).
    closure : contact-value closure name.
    particles : N, 100 <= N <= 1e8.
    step : nominal collisions per particle per step, 0 < step <= 1 (``dsmc.step``).
    seed : seed of numpy's default Generator (PCG64), ``dsmc.seed``.
    init : initial velocity distribution (:class:`dsmc.setup.Init`).
    sample_every : collisions per particle between samples, > 0.
    kernel : collision-stage implementation, ``dsmc.kernel``: "auto" (numba if importable),
        "numpy" (the reference), or "numba" (error if numba is missing).
    scheme : ``dsmc.scheme``: "ntc" (default; partner uniform in the one cell, contact direction from
        ``p(s) ~ g^.s``) or "enskog" (the paper's literal selection: contact point uniform on the sphere,
        accepted with ``Theta(-g.s)|g.s|``, four times more candidates): the same gas in 0D.
    """

    alpha: float
    phi: float = 0.01
    closure: str = "carnahan_starling"
    particles: int = 100_000
    step: float = DEFAULT_STEP
    seed: int = 0
    init: Init = Init.MAXWELLIAN
    sample_every: float = 1.0
    kernel: str = "auto"
    scheme: str = "ntc"

    def __post_init__(self):
        object.__setattr__(self, "alpha", check_alpha(self.alpha))
        cl = get_closure(self.closure)
        cl.check_phi(self.phi)
        object.__setattr__(self, "closure", cl.name)
        object.__setattr__(self, "phi", float(self.phi))
        if not (isinstance(self.particles, (int, np.integer)) and 100 <= self.particles <= 10**8):
            raise ValueError(f"particles = {self.particles!r} is outside the valid range 100 <= particles <= 1e8 (an integer)")
        object.__setattr__(self, "particles", int(self.particles))
        if not (0.0 < float(self.step) <= 1.0):
            raise ValueError(f"step = {self.step!r} collisions per particle per step is outside the valid range (0, 1]")
        object.__setattr__(self, "step", float(self.step))
        if not (isinstance(self.seed, (int, np.integer)) and self.seed >= 0):
            raise ValueError(f"seed = {self.seed!r} is outside the valid range: an integer >= 0")
        object.__setattr__(self, "seed", int(self.seed))
        if not (0.0 < float(self.sample_every) <= 100.0):
            raise ValueError(f"sample_every = {self.sample_every!r} collisions per particle is outside the valid range (0, 100]")
        object.__setattr__(self, "sample_every", float(self.sample_every))
        try:
            object.__setattr__(self, "init", Init(self.init))
        except ValueError:
            raise ValueError(f"init = {self.init!r} is not one of {[k.value for k in Init]}") from None
        from granhydro.scene import DSMCKernel

        try:
            k = DSMCKernel(getattr(self.kernel, "value", self.kernel))
        except ValueError:
            raise ValueError(f"kernel = {self.kernel!r} is not one of {[k.value for k in DSMCKernel]}") from None
        object.__setattr__(self, "kernel", k.value)
        if getattr(self.scheme, "value", self.scheme) not in ("ntc", "enskog"):
            raise ValueError(f"scheme = {self.scheme!r} is not one of ['ntc', 'enskog']")
        object.__setattr__(self, "scheme", getattr(self.scheme, "value", self.scheme))
        if k is DSMCKernel.NUMBA:
            from . import compiled

            compiled.require()

    @property
    def kernel_used(self):
        """The kernel a run uses (:class:`granhydro.scene.DSMCKernel`): ``auto`` resolved."""
        from .engine import resolve_kernel

        return resolve_kernel(self.scene())

    @property
    def n(self) -> float:
        return float(n_from_phi(self.phi))

    @property
    def chi(self) -> float:
        return float(get_closure(self.closure).chi(self.phi))

    def case_text(self) -> str:
        """The 0D scene of this run as a case file (the run folder's ``case.toml``)."""
        return (
            'description = "homogeneous cooling state (dsmc hcs): the 0D scene of the DSMC engine"\n\n'
            f"[material]\nalpha = {self.alpha!r}\nphi = {self.phi!r}\nclosure = \"{self.closure}\"\n\n"
            "[domain]\ndimension = 0\n\n[initial]\nkind = \"hcs\"\n\n"
            "[output]\nvtk = false\nprogress = false\n\n"
            # ntc (default): in the one cell of the homogeneous scene the same law as enskog (4x fewer
            # candidates in the numpy path), without the collisional-transfer sums the HCS statistics do not use
            f"[dsmc]\nparticles = {self.particles}\nseed = {self.seed}\nstep = {self.step!r}\n"
            f"kernel = \"{self.kernel}\"\nscheme = \"{self.scheme}\"\n"
        )

    def scene(self):
        """The ``domain.dimension = 0`` :class:`granhydro.scene.Scene` the engine runs."""
        from granhydro.scene import parse_scene

        return parse_scene(self.case_text())

    def as_meta(self) -> dict:
        d = asdict(self)
        d["init"] = self.init.value
        return d  # kernel as requested; outputs' metadata records the one used

    @classmethod
    def from_meta(cls, d: dict) -> "HCSConfig":
        return cls(**{k: d[k] for k in ("alpha", "phi", "closure", "particles", "step", "seed", "init",
                                          "sample_every", "kernel") if k in d}, scheme=d.get("scheme", "ntc"))


@dataclass(frozen=True)
class Sample:
    """Observables at one sample and what happened since the previous one.

    collisions_per_particle : C, collisions per particle since t = 0.
    time : physical time t.
    log_T : ln of the physical temperature.
    a2 : kurtosis (3/5) <V^4>/<V^2>^2 - 1 (instantaneous).
    tail : fraction of particles with |V| >= 3 v0.
    d_log_T, d_collisions : change of ln T and of C since the previous sample.
    expected_collisions : Enskog Maxwellian prediction of d_collisions,
        ``int 4 sqrt(pi) chi n sqrt(T) dt`` over the interval (per particle).
    hist : counts of c = |V|/v0 in :data:`SPEED_BINS` (last bin open-ended).
    """

    collisions_per_particle: float
    time: float
    log_T: float
    a2: float
    tail: float
    d_log_T: float
    d_collisions: float
    expected_collisions: float
    hist: np.ndarray = field(repr=False)


def measure(engine, previous: Sample | None, expected_at_previous: float) -> Sample:
    """The HCS observables of the 0D engine now (read-only on the particles)."""
    v = engine.v
    sp2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2]
    N = engine.N
    m2 = float(sp2.mean())
    m4 = float(np.dot(sp2, sp2)) / N
    T_int = m2 / 3.0
    c2 = sp2 / (2.0 * T_int)  # (V / v0)^2
    tail = float(np.count_nonzero(c2 >= TAIL_C * TAIL_C)) / N
    dc = SPEED_BINS[1] - SPEED_BINS[0]
    idx = np.minimum((np.sqrt(c2) / dc).astype(np.int64), SPEED_BINS.size - 2)
    hist = np.bincount(idx, minlength=SPEED_BINS.size - 1)
    log_T = math.log(T_int) + 2.0 * engine.log_scale
    C = engine.collisions_per_particle
    return Sample(
        collisions_per_particle=C,
        time=engine.time,
        log_T=log_T,
        a2=0.6 * m4 / (m2 * m2) - 1.0,
        tail=tail,
        d_log_T=log_T - (previous.log_T if previous is not None else log_T),
        d_collisions=C - (previous.collisions_per_particle if previous is not None else C),
        expected_collisions=engine.expected_collisions - expected_at_previous,
        hist=hist.astype(np.int32),
    )


class HCSSampling:
    """The HCS sampling as an updater of the run loop (:class:`granhydro.run.Updater`): a :class:`Sample`
    every ``sample_every`` collisions per particle (then ``progress`` and ``on_sample``, which only read)."""

    def __init__(self, run: "HCSRun", progress=None, on_sample=None):
        self.run, self.progress, self.on_sample = run, progress, on_sample

    def update(self, clock) -> None:
        r = self.run
        C = r.engine.collisions_per_particle
        if C >= r.next_sample:
            s = r.take_sample()
            if self.progress is not None:
                self.progress(r)
            if self.on_sample is not None:
                self.on_sample(r, s)


class HCSRun:
    """A ``dsmc hcs`` run: the 0D scene's engine (:attr:`engine`), its samples, its checkpoint state.

    ``HCSRun(config)`` starts afresh (sample 0 is the initial state); ``HCSRun(config, state)`` continues
    the checkpoint ``state = (arrays, meta)`` of :meth:`state` bit for bit (engine and samples).
    ``run(until)`` advances to ``until`` collisions per particle on the shared run loop.
    """

    def __init__(self, config: HCSConfig, state: tuple[dict, dict] | None = None):
        from .engine import SceneDSMC

        self.config = config
        self.scene = config.scene()
        self.engine = SceneDSMC(self.scene, 0, state, init=config.init)
        self.samples: list[Sample] = []
        if state is None:
            self.expected_at_sample = 0.0
            self.next_sample = 0.0
            self.take_sample()
        else:
            self._restore_samples(*state)

    # -- views of the engine ----------------------------------------------------------------
    @property
    def kernel(self):
        return self.engine.kernel

    @property
    def counters(self):
        return self.engine.counters

    @property
    def steps(self) -> int:
        return self.engine.step_count

    @property
    def collisions(self) -> int:
        return self.engine.collisions

    @property
    def collisions_per_particle(self) -> float:
        return self.engine.collisions_per_particle

    # -- samples ------------------------------------------------------------------------------
    def take_sample(self) -> Sample:
        """Measure now, append to :attr:`samples`, move the next sample on (the sampling step of the loop)."""
        s = measure(self.engine, self.samples[-1] if self.samples else None, self.expected_at_sample)
        self.samples.append(s)
        self.expected_at_sample = self.engine.expected_collisions
        C, every = s.collisions_per_particle, self.config.sample_every
        while self.next_sample <= C:
            self.next_sample += every
        return s

    def series(self) -> dict[str, np.ndarray]:
        """The samples as columns (read-only copy)."""
        return {k: np.array([getattr(s, k) for s in self.samples], dtype=float) for k in SAMPLE_COLUMNS}

    def histograms(self) -> np.ndarray:
        return np.array([s.hist for s in self.samples])

    # -- the run ------------------------------------------------------------------------------
    def run(self, until: float, progress=None, on_sample=None, out=None, restart_meta: dict | None = None,
            max_steps: int | None = None, wall_time: float | None = None, checkpoint_wall: float | None = None):
        """Advance to ``until`` collisions per particle on the shared run loop (:class:`granhydro.run.RunLoop`).

        The sampling is the updater :class:`HCSSampling`; ``progress(run)`` and ``on_sample(run, sample)``
        are called after each sample and must only read.  ``out``: the run folder; a checkpoint
        (:meth:`state`) is written there at every stop and every ``checkpoint_wall`` seconds.
        ``restart_meta``: the meta of the checkpoint this run was built from (the writers resume).
        ``max_steps``, ``wall_time``: stop this call early (counted from its start; the run continues on
        a restart).  Returns the loop's :class:`granhydro.run.RunResult` (``reason``: ``"collisions"``,
        ``"max_steps"``, ``"wall_time"`` or ``"interrupt"`` on Ctrl-C / SIGTERM, taken at the end of a step).
        """
        from granhydro.output import CheckpointWriter, Writers
        from granhydro.run import RunLoop, RunOutput, Stops

        output = None
        if out is not None:
            ck = CheckpointWriter(out, None, state=self.state, every_wall=checkpoint_wall)
            output = RunOutput(self.engine, Writers([ck]), out, restart=restart_meta is not None)
        stops = Stops(collisions=float(until), max_steps=math.inf if max_steps is None else max_steps,
                      wall_time=math.inf if wall_time is None else wall_time)
        return RunLoop(self.engine, stops, output=output, updaters=[HCSSampling(self, progress, on_sample)]).run(
            restart_meta)

    # -- checkpoint ---------------------------------------------------------------------------
    def state(self) -> tuple[dict, dict]:
        """``(arrays, meta)`` of a checkpoint: the engine's state plus the samples (``hcs_samples`` with the
        columns :data:`SAMPLE_COLUMNS`, ``hcs_hist``), the next sample and the run's configuration."""
        arrays = self.engine.state_arrays()
        arrays["hcs_samples"] = np.array([[getattr(s, k) for k in SAMPLE_COLUMNS] for s in self.samples], dtype=float)
        arrays["hcs_hist"] = self.histograms().astype(np.int32)
        meta = self.engine.state_meta()
        meta.update(code=CODE, case_text=self.config.case_text(), hcs_config=self.config.as_meta(),
                    hcs_next_sample=self.next_sample, hcs_expected_at_sample=self.expected_at_sample)
        return arrays, meta

    def _restore_samples(self, arrays: dict, meta: dict) -> None:
        from granhydro.output import CheckpointError

        for k in ("hcs_samples", "hcs_hist"):
            if k not in arrays:
                raise CheckpointError(f"checkpoint lacks the dsmc hcs array {k!r} (has {sorted(arrays)})")
        rows, hist = np.asarray(arrays["hcs_samples"], dtype=float), np.asarray(arrays["hcs_hist"])
        if rows.ndim != 2 or rows.shape[1] != len(SAMPLE_COLUMNS) or hist.shape != (rows.shape[0], SPEED_BINS.size - 1):
            raise CheckpointError(f"checkpoint arrays hcs_samples {rows.shape} / hcs_hist {hist.shape} do not match "
                                  f"({len(SAMPLE_COLUMNS)} columns, {SPEED_BINS.size - 1} bins)")
        self.samples = [Sample(*(float(x) for x in r), hist=h.astype(np.int32)) for r, h in zip(rows, hist)]
        self.next_sample = float(meta["hcs_next_sample"])
        self.expected_at_sample = float(meta["hcs_expected_at_sample"])
