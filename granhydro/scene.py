"""Scenes: the TOML case files that describe one run, loaded into frozen dataclasses.

A scene file has the sections below.  ``material``, ``domain``, ``initial``, ``stop`` and
``output`` are generic (the FiPy hydrodynamics and the DSMC read the same ones); ``numerics``
belongs to the hydrodynamic solver only, and a ``[dsmc]`` section is the DSMC's
(:data:`EXTENSION_SECTIONS`: kept as a plain table, validated at load against :class:`DSMCSettings`).

Every key documents its unit.  Unknown keys, wrong types and out-of-range values raise
:class:`SceneError` (a :class:`ValueError`) naming the key, its value and the valid range,
before anything is run or written.  ``key=value`` overrides (``domain.cells=64``) are applied
to the raw table before validation, so they are checked the same way.

Units: code units ``m = sigma = k_B = 1``; temperatures are in an energy unit epsilon
(``material.T0`` is given in epsilon) and times in ``sigma sqrt(m/epsilon)``.  ``l = v0/nu_H`` is the HCS length unit (constant in time), ``L_perp`` and ``L_par``
are the critical box sides of the shear and heat instabilities (:mod:`granhydro.stability`).
Scaled HCS variables: ``s`` (``ds = nu_H dt``), ``rho = n/<n> - 1``, ``u = U/v0_H``, ``theta = T/T_H``.
"""
from __future__ import annotations

import dataclasses
import enum
import math
import tomllib
import typing
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

__all__ = [
    "SceneError",
    "LengthUnit",
    "InitialKind",
    "Variables",
    "TimeScheme",
    "LinearSolver",
    "Diffusion",
    "Material",
    "Domain",
    "Initial",
    "Numerics",
    "Stop",
    "Output",
    "Scene",
    "load_scene",
    "parse_scene",
    "scene_from_dict",
    "scene_to_toml",
    "apply_overrides",
    "packaged_case",
    "DEFAULT_CASE",
    "EXTENSION_SECTIONS",
    "key_table",
    "scene_sections",
    "DSMCScheme",
    "DSMCKernel",
    "DSMCSettings",
    "DriveKind",
    "DriveSettings",
    "drive_settings",
    "WallKind",
    "Walls",
]

#: The packaged scene ``granhydro run`` runs without a case file.
DEFAULT_CASE = "default_cluster_2d.toml"
#: Sections other tools own; kept as raw tables (``[dsmc]`` is validated at load, the others by their owners).
EXTENSION_SECTIONS = ("dsmc", "drive", "walls", "model", "kinetic")
AXES = ("x", "y", "z")


class SceneError(ValueError):
    """A scene that cannot be run: names the key, the value and the valid range."""


class LengthUnit(str, enum.Enum):
    SIGMA = "sigma"  # particle diameter
    L = "l"  # HCS mean free path l = v0/nu_H
    L_PERP = "L_perp"  # critical box side of the shear instability
    L_PAR = "L_par"  # critical box side of the longitudinal (heat) instability
    L_MAX = "L_max"  # the larger of L_perp and L_par


class InitialKind(str, enum.Enum):
    HCS = "hcs"  # uniform homogeneous cooling state
    SHEAR = "shear"  # one transverse-velocity Fourier mode
    LONGITUDINAL = "longitudinal"  # one eigenmode of the longitudinal 3x3 problem (branch 0 = heat mode)
    NOISE = "noise"  # random fields, band-limited


class Variables(str, enum.Enum):
    SCALED = "scaled"  # HCS-scaled (autonomous) variables: the HCS is a steady state
    PHYSICAL = "physical"  # physical variables: T decays by Haff's law


class TimeScheme(str, enum.Enum):
    SSPRK3 = "ssprk3"  # Shu-Osher three-stage, third order (default)
    SSPRK2 = "ssprk2"  # Heun, second order
    EULER = "euler"  # forward Euler, first order (tests of the order only)
    FIPY_IMEX = "fipy_imex"  # FiPy terms, IMEX ARS(2,2,2): implicit diffusion/cooling, explicit convection; second order
    FIPY_EULER = "fipy_euler"  # FiPy terms, IMEX Euler (backward Euler implicit part); first order


class Diffusion(str, enum.Enum):
    """``numerics.diffusion``: how the explicit schemes take the viscous and heat fluxes (granhydro.solver.sts)."""

    EXPLICIT = "explicit"  # in the SSP Runge-Kutta stages, under the diffusion step limit (default)
    STS = "sts"  # super-time-stepped: RKL2 half steps around the hyperbolic step (Strang), no diffusion step limit


class LinearSolver(str, enum.Enum):
    """FiPy SciPy linear solvers of the implicit schemes (``fipy.solvers.scipy``; never PETSc)."""

    LU = "lu"  # sparse LU (SuperLU): exact to round-off
    BICGSTAB = "bicgstab"  # Jacobi-preconditioned BiCGSTAB
    GMRES = "gmres"  # Jacobi-preconditioned GMRES
    CG = "cg"  # Jacobi-preconditioned conjugate gradients (the matrices are symmetric)
    CGS = "cgs"  # conjugate gradients squared


def _meta(unit: str, lo=None, hi=None, lo_open=False, hi_open=False, doc: str = "", inf_ok: bool = False):
    """Field metadata: unit, range, doc; ``inf_ok``: ``inf`` is allowed and means "no limit"."""
    return {"unit": unit, "lo": lo, "hi": hi, "lo_open": lo_open, "hi_open": hi_open, "doc": doc, "inf_ok": inf_ok}


# --------------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Material:
    """The gas: restitution, mean solid fraction, closure, initial temperature."""

    alpha: float = field(default=0.9, metadata=_meta("1", 0.0, 1.0, lo_open=True, doc="coefficient of normal restitution"))
    phi: float = field(default=0.1, metadata=_meta("1", 0.0, 0.63, lo_open=True, doc="mean solid fraction pi n sigma^3/6"))
    closure: str = field(default="carnahan_starling", metadata=_meta("-", doc="contact-value closure name"))
    phi_max: float = field(default=float("nan"), metadata=_meta("1", doc="closure validity limit (nan: closure default)"))
    T0: float = field(default=1.0, metadata=_meta("eps (energy unit)", 1e-100, 1e100, doc="initial mean temperature; sets the time unit"))
    transport: str = field(default="kinetic_model", metadata=_meta("-", doc="transport set: kinetic_model (the paper's) or enskog (Garzo-Dufty 1999)"))

    def __post_init__(self):
        from .closures import get_closure
        from .transport import get_transport

        try:
            cl = get_closure(self.closure, None if math.isnan(self.phi_max) else self.phi_max)
            cl.check_phi(self.phi, "material.phi")
        except ValueError as exc:  # the closure names its own field (closure.phi_max) or ours: the scene's key
            text = str(exc).replace("closure.phi_max", "material.phi_max")
            raise SceneError(text if text.startswith("material.") else f"material: {text}") from None
        object.__setattr__(self, "phi_max", float(cl.phi_max))  # resolved: nan -> the closure's default
        try:
            ts = get_transport(self.transport)
            # the generic range and type checks of alpha and phi come with the scene; here only the set's own range
            if isinstance(self.alpha, (int, float)) and 0.0 < self.alpha <= 1.0:
                ts.check_alpha(self.alpha)
            if isinstance(self.phi, (int, float)):
                ts.check_phi(self.phi, "material.phi")
        except ValueError as exc:
            raise SceneError(f"material.{exc}" if str(exc).startswith("transport") else f"material: {exc}") from None

    @property
    def transport_obj(self):
        """The :class:`~granhydro.transport.TransportSet` named by ``transport``."""
        from .transport import get_transport

        return get_transport(self.transport)

    @property
    def closure_obj(self):
        from .closures import get_closure

        return get_closure(self.closure, None if math.isnan(self.phi_max) else self.phi_max)


@dataclass(frozen=True)
class Domain:
    """A periodic box.  ``dimension = 0`` is a homogeneous scene (no grid: an ODE)."""

    dimension: int = field(default=2, metadata=_meta("-", 0, 3, doc="resolved directions (0 = homogeneous)"))
    length: tuple[float, ...] = field(default=(4.0,), metadata=_meta("length_unit", 0.0, None, lo_open=True, doc="box side(s); one value for a cube"))
    length_unit: LengthUnit = field(default=LengthUnit.L_MAX, metadata=_meta("-", doc="unit of length"))
    cells: tuple[int, ...] = field(default=(64,), metadata=_meta("-", 3, 4096, doc="cells per side; one value for all sides"))

    def __post_init__(self):
        d = self.dimension
        for name in ("length", "cells"):
            v = getattr(self, name)
            if d > 0 and len(v) not in (1, d):
                raise SceneError(f"domain.{name} = {list(v)!r} must have 1 or dimension = {d} entries")

    def sides(self) -> tuple[float, ...]:
        return tuple(self.length) * self.dimension if len(self.length) == 1 else tuple(self.length)

    def shape(self) -> tuple[int, ...]:
        return tuple(self.cells) * self.dimension if len(self.cells) == 1 else tuple(self.cells)


@dataclass(frozen=True)
class Initial:
    """Initial state: the HCS (uniform, mean temperature T0, U = 0) plus a perturbation.

    Amplitudes are in scaled units: velocity in v0 = sqrt(2 T0), density and temperature relative.
    """

    kind: InitialKind = field(default=InitialKind.NOISE, metadata=_meta("-", doc="hcs | shear | longitudinal | noise"))
    amplitude: float = field(default=0.01, metadata=_meta("scaled", 0.0, 0.5, doc="mode amplitude or noise rms"))
    mode: int = field(default=1, metadata=_meta("-", 1, 1024, doc="wave number index: k = 2 pi mode / L; also below half the cells along direction (Nyquist)"))
    direction: str = field(default="x", metadata=_meta("-", doc="axis of the wave vector (x, y, z)"))
    component: str = field(default="y", metadata=_meta("-", doc="velocity component of a shear mode (x, y, z)"))
    branch: int = field(default=0, metadata=_meta("-", 0, 2, doc="longitudinal eigenmode index, by real part (0 = heat mode)"))
    fields: tuple[str, ...] = field(default=("u",), metadata=_meta("-", doc="noise in: u, rho, theta"))
    cutoff: int = field(default=4, metadata=_meta("-", 1, 4096, doc="noise spectrum: Fourier indices |m| <= cutoff"))
    seed: int = field(default=1, metadata=_meta("-", 0, None, doc="noise random seed"))

    def __post_init__(self):
        for name in ("direction", "component"):
            if getattr(self, name) not in AXES:
                raise SceneError(f"initial.{name} = {getattr(self, name)!r} is not one of x, y, z")
        if self.kind is InitialKind.SHEAR and self.direction == self.component:
            raise SceneError(f"initial.component = {self.component!r} must differ from initial.direction for a shear mode")
        bad = [f for f in self.fields if f not in ("u", "rho", "theta")]
        if bad or not self.fields:
            raise SceneError(f"initial.fields = {list(self.fields)!r}: valid entries are u, rho, theta (at least one)")


@dataclass(frozen=True)
class Numerics:
    """Hydrodynamic solver settings (the DSMC ignores this section)."""

    variables: Variables = field(default=Variables.SCALED, metadata=_meta("-", doc="scaled (HCS) or physical variables"))
    time_scheme: TimeScheme = field(default=TimeScheme.SSPRK3, metadata=_meta("-", doc="ssprk3 | ssprk2 | euler | fipy_imex | fipy_euler"))
    cfl: float = field(default=0.5, metadata=_meta("1", 0.0, 1.5, lo_open=True, doc="dt <= cfl dx / max(c + |U|)"))
    fourier: float = field(default=0.5, metadata=_meta("1", 0.0, 1.2, lo_open=True, doc="dt <= fourier / (2 D sum 1/dx^2), D the largest diffusivity"))
    collision_dt: float = field(default=0.5, metadata=_meta("mean free times", 0.0, 2.0, lo_open=True, doc="dt <= collision_dt / max nu"))
    dt_max: float = field(default=math.inf, metadata=_meta("scaled time s (ds = nu_H dt)", 0.0, None, lo_open=True, doc="largest step, in scaled time at the current HCS clock", inf_ok=True))
    convection: str = field(default="central", metadata=_meta("-", doc="central | upwind | muscl: added face dissipation (granhydro.solver.convection)"))
    rhie_chow: float = field(default=0.25, metadata=_meta("1", 0.0, 1.0, doc="pressure-smoothing face correction of the mass flux (0 = off)"))
    # implicit (fipy_*) schemes only; the explicit schemes ignore them
    solver: LinearSolver = field(default=LinearSolver.BICGSTAB, metadata=_meta("-", doc="fipy_*: linear solver, lu | bicgstab | gmres | cg | cgs (FiPy SciPy)"))
    tolerance: float = field(default=1e-10, metadata=_meta("1 (residual / |rhs|)", 0.0, 1e-3, lo_open=True, doc="fipy_*: linear-solve tolerance, |A x - b| <= tolerance |b|"))
    sweeps: int = field(default=2, metadata=_meta("-", 1, 50, doc="fipy_*: nonlinear sweeps per implicit stage (coefficients lagged; 2 keeps second order)"))

    # explicit schemes: which implementation of the right-hand side (granhydro.solver.kernels)
    kernel: str = field(default="auto", metadata=_meta("-", doc="auto | numpy | numba: compiled fused right-hand side (auto: numba if importable)"))
    positivity: bool = field(default=True, metadata=_meta("-", doc="explicit schemes: keep n and T positive by a local Rusanov fallback on troubled stages (granhydro.solver.positivity)"))
    # explicit schemes: super-time-stepped diffusion (granhydro.solver.sts)
    diffusion: Diffusion = field(default=Diffusion.EXPLICIT, metadata=_meta("-", doc="explicit | sts: viscous and heat fluxes in the RK stages under the diffusion limit, or in RKL2 super-steps around the hyperbolic step (Strang)"))
    sts_max_stages: int = field(default=40, metadata=_meta("stages", 2, 1000, doc="diffusion = sts: most RKL2 stages per half step (caps dt at fourier (s^2 + s - 2)/2 explicit diffusion limits)"))
    # explicit schemes: free-streaming cap on the diffusivities in voids (granhydro.solver.knudsen)
    knudsen_cap: float = field(default=0.0, metadata=_meta("dx_min sqrt(T/m) (D_max = C dx_min v_T)", 0.0, 1000.0, doc="0 = off; C > 0: each diffusivity D -> D / (1 + (D/D_max)^4)^(1/4), D_max = C dx_min sqrt(T/m)"))

    def __post_init__(self):
        if self.convection not in ("central", "upwind", "muscl"):
            raise SceneError(f"numerics.convection = {self.convection!r} is not a known scheme; valid: central, upwind, muscl")
        if self.kernel not in ("auto", "numpy", "numba"):
            raise SceneError(f"numerics.kernel = {self.kernel!r} is not known; valid: auto, numpy, numba")
        if self.diffusion is Diffusion.STS and self.time_scheme.value.startswith("fipy_"):
            raise SceneError(f"numerics.diffusion = 'sts' needs an explicit numerics.time_scheme (ssprk3, ssprk2, euler), "
                             f"not {self.time_scheme.value!r} (its diffusion is implicit already); valid: 'explicit'")
        if self.knudsen_cap != 0.0:
            if not (math.isfinite(self.knudsen_cap) and 0.0 < self.knudsen_cap <= 1000.0):
                raise SceneError(f"numerics.knudsen_cap = {self.knudsen_cap!r} is out of range; valid: 0 (off) or 0 < C <= 1000 "
                                 f"(D_max = C dx_min sqrt(T/m))")
            if self.time_scheme.value.startswith("fipy_") or self.diffusion is Diffusion.STS:
                what = f"numerics.time_scheme = {self.time_scheme.value!r}" if self.time_scheme.value.startswith("fipy_") else "numerics.diffusion = 'sts'"
                raise SceneError(f"numerics.knudsen_cap = {self.knudsen_cap!r} is not applied with {what}; valid: "
                                 f"an explicit time_scheme with diffusion = 'explicit', or knudsen_cap = 0")


@dataclass(frozen=True)
class Stop:
    """When to stop: whichever limit is reached first (inf = no limit)."""

    scaled_time: float = field(default=200.0, metadata=_meta("1/nu_H (s)", 0.0, None, lo_open=True, doc="scaled time s", inf_ok=True))
    collisions: float = field(default=math.inf, metadata=_meta("per particle", 0.0, None, lo_open=True, doc="collisions per particle", inf_ok=True))
    wall_time: float = field(default=math.inf, metadata=_meta("s", 0.0, None, lo_open=True, doc="wall-clock seconds", inf_ok=True))
    max_steps: int = field(default=10**9, metadata=_meta("-", 1, None, doc="time steps"))
    max_phi: float = field(default=0.45, metadata=_meta("1", 0.0, 1.0, lo_open=True, doc="stop when the largest local phi exceeds this (default 0.45: the late cluster stage beyond it needs cells finer than the default's; 1: no limit)"))


class OutputFormat(str, enum.Enum):
    VTK = "vtk"  # one .vtr per snapshot + a .pvd index (granhydro/output/vtk.py)
    XDMF = "xdmf"  # one .xdmf + one .h5 per series (meshio + h5py, granhydro/output/xdmf.py): large 3D runs


class StructureFactor(str, enum.Enum):
    """``output.structure_factor``: the in-run cluster statistics (granhydro.analysis.cluster_writer)."""

    AUTO = "auto"  # on for noise-initialised periodic 2D/3D hydrodynamic scenes
    ON = "on"
    OFF = "off"


@dataclass(frozen=True)
class Output:
    """What is written, where and how often."""

    dir: str = field(default="granhydro-run", metadata=_meta("path", doc="output directory (relative to the working directory)"))
    diagnostics_every: int = field(default=10, metadata=_meta("steps", 1, None, doc="diagnostics CSV row every N steps"))
    snapshot_interval: float = field(default=0.0, metadata=_meta("1/nu_H (s)", 0.0, None, doc="VTK snapshot every this scaled time (0: first and last only)"))
    checkpoint_every: int = field(default=0, metadata=_meta("steps", 0, None, doc="checkpoint every N steps (0: none by step count; output.checkpoint_wall and every stop still write one)"))
    vtk: bool = field(default=True, metadata=_meta("-", doc="write VTK snapshots"))
    progress: bool = field(default=True, metadata=_meta("-", doc="tqdm progress bar"))
    checkpoint_wall: float = field(default=600.0, metadata=_meta("s (wall clock)", 0.0, 1e7, doc="also checkpoint every this many wall-clock seconds (0: off)"))
    format: OutputFormat = field(default=OutputFormat.VTK, metadata=_meta("-", doc="field series: vtk (.vtr per snapshot + .pvd) | xdmf (one .xdmf + .h5 per series, needs h5py)"))
    # cluster statistics written during the run (granhydro.analysis.cluster_writer, docs/clusters.md)
    structure_factor: StructureFactor = field(default=StructureFactor.AUTO, metadata=_meta("-", doc="auto | on | off: S(k, s), E_perp(k, s) and L(s) written during the run (auto: on for noise-initialised periodic 2D/3D scenes)"))
    structure_factor_interval: float = field(default=2.0, metadata=_meta("1/nu_H (s)", 0.0, 1e6, lo_open=True, doc="scaled-time interval of the in-run cluster statistics (also at the start and at every stop)"))

    def __post_init__(self):
        if self.format is OutputFormat.XDMF and self.vtk:
            from .output.xdmf import require_h5py

            try:
                require_h5py()
            except ImportError as exc:
                raise SceneError(str(exc)) from None


class DSMCScheme(str, enum.Enum):
    AUTO = "auto"  # ntc for the boltzmann closure (chi = 1, no collisional transfer), else enskog
    ENSKOG = "enskog"  # section 4: partner from the cell of a random contact point at distance sigma
    NTC = "ntc"  # Bird's no-time-counter scheme within collision cells (dilute)


class DSMCKernel(str, enum.Enum):
    AUTO = "auto"  # numba if importable, else numpy
    NUMPY = "numpy"  # vectorised reference (dsmc.spatial, dsmc.collisions)
    NUMBA = "numba"  # compiled loop with per-cell majorants (dsmc.kernels)


#: Smallest mean number of DSMC particles per collision cell ``dsmc run`` accepts (docs/accuracy.md).
DSMC_MIN_PER_CELL = 2


@dataclass(frozen=True)
class DSMCSettings:
    """The ``[dsmc]`` section: settings of the particle simulation (``granhydro run`` ignores it).

    Validated when the scene is loaded (unknown keys and out-of-range values are refused); the
    DSMC reads it through :attr:`Scene.dsmc`.  See docs/dsmc_scenes.md.
    """

    particles: int = field(default=20000, metadata=_meta("-", 100, 10**8, doc="simulated particles per replica"))
    replicas: int = field(default=1, metadata=_meta("-", 1, 10000, doc="independent replicas (seeds seed, seed+1, ...)"))
    subcells: int = field(default=0, metadata=_meta("-", 0, 64, doc="collision cells per output cell, per resolved axis (0: auto, cells <= l/4 at the densest smoothed output cell, re-evaluated every 10 steps)"))
    step: float = field(default=0.1, metadata=_meta("mean free times", 0.0, 1.0, lo_open=True, doc="time step: Enskog collisions per particle per step at the mean density and T_H"))
    window: float = field(default=1.0, metadata=_meta("1/nu_H (s)", 0.0, None, doc="time window each VTK snapshot averages over (0: one step)"))
    blocks: int = field(default=4, metadata=_meta("-", 2, 64, doc="sub-blocks per window for single-replica standard errors"))
    chi_relax: float = field(default=1.0, metadata=_meta("mean free times", 0.0, None, doc="relaxation time of the smoothed cell density chi is evaluated at (0: instantaneous)"))
    chi_width: float = field(default=1.0, metadata=_meta("sigma", 0.0, 100.0, doc="width of the box of collision cells whose mean smoothed density chi sees at a contact midpoint (0: the midpoint's cell alone)"))
    scheme: DSMCScheme = field(default=DSMCScheme.AUTO, metadata=_meta("-", doc="auto | enskog | ntc"))
    seed: int = field(default=0, metadata=_meta("-", 0, None, doc="seed of the first replica"))
    kernel: DSMCKernel = field(default=DSMCKernel.AUTO, metadata=_meta("-", doc="auto | numpy | numba (collision-stage implementation)"))


@dataclass(frozen=True)
class Scene:
    material: Material = field(default_factory=Material)
    domain: Domain = field(default_factory=Domain)
    initial: Initial = field(default_factory=Initial)
    numerics: Numerics = field(default_factory=Numerics)
    stop: Stop = field(default_factory=Stop)
    output: Output = field(default_factory=Output)
    #: extension sections (``[dsmc]``), raw; validated by their owners
    extensions: dict = field(default_factory=dict, compare=False)
    #: free text (the case file's purpose), optional
    description: str = ""

    def __post_init__(self):
        _check_sections(self)  # types and ranges also when built in Python, not only from TOML
        if "walls" in self.extensions:
            self.walls  # noqa: B018 - validates [walls] against the domain (walls.check_domain)
        if self.domain.dimension == 0 and self.initial.kind is not InitialKind.HCS:
            raise SceneError(f"initial.kind = {self.initial.kind.value!r} needs domain.dimension >= 1 (a homogeneous scene has no modes)")
        d = self.domain.dimension
        if self.initial.kind in (InitialKind.SHEAR, InitialKind.LONGITUDINAL):
            if AXES.index(self.initial.direction) >= d:
                raise SceneError(f"initial.direction = {self.initial.direction!r} is not a resolved axis of a {d}D domain")
            n_axis = self.domain.shape()[AXES.index(self.initial.direction)]
            if not 2 * self.initial.mode < n_axis:  # at or above the grid's Nyquist index the mode aliases
                raise SceneError(
                    f"initial.mode = {self.initial.mode} along {self.initial.direction} needs more than twice as many cells "
                    f"(domain.cells = {n_axis} there); valid range 1 <= mode <= {max((n_axis - 1) // 2, 0)}, or more cells")
        if d:
            dx = min(L / N for L, N in zip(self.box_sigma(), self.domain.shape()))
            if not (MIN_CELL_SIGMA <= dx and math.isfinite(dx)):
                raise SceneError(
                    f"domain.length = {list(self.domain.length)!r} {self.domain.length_unit.value} with domain.cells = "
                    f"{list(self.domain.cells)!r} gives cells of {dx:.3g} sigma: outside the valid range "
                    f"{MIN_CELL_SIGMA} sigma <= dx < inf"
                )
        if self.numerics.diffusion is Diffusion.STS:  # the split step of granhydro.solver.sts: periodic free cooling only
            where = [k for k in ("walls", "drive") if k in self.extensions]
            if not d or where or self.extensions.get("model", {}).get("level") == "kinetic":
                raise SceneError(
                    f"numerics.diffusion = 'sts' needs a periodic freely cooling hydrodynamic scene of dimension >= 1; this one is "
                    f"{'a kinetic-level' if not where and d else (f'[{where[0]}]' if where else '0D')} scene (valid: 'explicit')")
        if self.output.structure_factor is StructureFactor.ON:  # periodic FFTs of a hydrodynamic run
            where = [k for k in ("walls", "drive") if k in self.extensions]
            if not d or where or self.extensions.get("model", {}).get("level") == "kinetic":
                raise SceneError(
                    f"output.structure_factor = 'on' needs a periodic hydrodynamic scene of dimension >= 1; this one is "
                    f"{'a kinetic-level' if not where and d else (f'[{where[0]}]' if where else '0D')} scene (valid: 'auto', 'off')")

    @property
    def dsmc(self) -> DSMCSettings:
        """The validated ``[dsmc]`` section (defaults when absent)."""
        cfg = _section("dsmc", DSMCSettings, self.extensions.get("dsmc", {}))
        d = self.domain.dimension
        if d:
            sub = max(cfg.subcells, 1)  # 0 (auto) respects the floor itself, from one collision cell per output cell
            ncoll = math.prod(self.domain.shape()) * sub ** d
            if cfg.particles < DSMC_MIN_PER_CELL * ncoll:
                how = f"subcells {sub}^{d}" if cfg.subcells else f"at least {sub}^{d} with subcells = 0 (auto)"
                raise SceneError(
                    f"dsmc.particles = {cfg.particles} is below the valid minimum {DSMC_MIN_PER_CELL} x collision cells = "
                    f"{DSMC_MIN_PER_CELL * ncoll} ({math.prod(self.domain.shape())} cells x {how}): "
                    f"with fewer than {DSMC_MIN_PER_CELL} particles per collision cell a cell's density is one particle's "
                    "weight (chi out of range) and the cell temperatures are biased; raise dsmc.particles or lower "
                    "domain.cells / dsmc.subcells (docs/accuracy.md)")
        return cfg

    @property
    def walls(self) -> "Walls | None":
        """The validated ``[walls]`` section, or None for an all-periodic scene (docs/walls.md)."""
        if "walls" not in self.extensions:
            return None
        w = _section("walls", Walls, self.extensions["walls"])
        w.check_domain(self)
        return w

    # --- derived lengths -------------------------------------------------------------
    def linear(self):
        from .stability import LinearHCS

        m = self.material
        return LinearHCS(m.alpha, m.phi, m.closure_obj, m.transport_obj)

    def length_scale_sigma(self) -> float:
        """The value of one ``domain.length_unit`` in sigma."""
        u = self.domain.length_unit
        if u is LengthUnit.SIGMA:
            return 1.0
        lin = self.linear()
        if u is LengthUnit.L:
            return lin.l
        val = {LengthUnit.L_PERP: lin.L_perp_sigma, LengthUnit.L_PAR: lin.L_par_sigma}.get(u)
        if u is LengthUnit.L_MAX:
            val = max(lin.L_perp_sigma, lin.L_par_sigma)
        if not (math.isfinite(val) and val > 0):
            raise SceneError(
                f"domain.length_unit = {u.value!r} is undefined here (critical length {val!r}: no instability "
                f"at alpha = {self.material.alpha}); valid: sigma or l"
            )
        return float(val)

    def box_sigma(self) -> tuple[float, ...]:
        s = self.length_scale_sigma() if self.domain.dimension else 1.0
        return tuple(s * L for L in self.domain.sides())


# --------------------------------------------------------------------------------------------
# generic loading
# --------------------------------------------------------------------------------------------
#: Smallest cell side (sigma): far below any hydrodynamic scale, above round-off of the grid geometry.
MIN_CELL_SIGMA = 1e-6

_SECTIONS = {"material": Material, "domain": Domain, "initial": Initial, "numerics": Numerics, "stop": Stop, "output": Output}


def _range_text(m) -> str:
    lo, hi = m.get("lo"), m.get("hi")
    left = "-inf <" if lo is None else (f"{lo} <" if m.get("lo_open") else f"{lo} <=")
    right = "< inf" if hi is None else (f"< {hi}" if m.get("hi_open") else f"<= {hi}")
    return f"{left} value {right}"


def _convert(key: str, tp, value, m):
    origin = typing.get_origin(tp)
    if origin is tuple:
        (inner, _ell) = typing.get_args(tp)
        seq = value if isinstance(value, (list, tuple)) else [value]
        return tuple(_convert(f"{key}[{i}]", inner, v, m) for i, v in enumerate(seq))
    if isinstance(tp, type) and issubclass(tp, enum.Enum):
        try:
            return tp(value)
        except ValueError:
            valid = ", ".join(e.value for e in tp)
            raise SceneError(f"{key} = {value!r} is not valid; valid values: {valid}") from None
    if tp is bool:
        if not isinstance(value, bool):
            raise SceneError(f"{key} = {value!r} must be a boolean (true/false)")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer() and math.isfinite(value):
                value = int(value)
            else:
                raise SceneError(f"{key} = {value!r} must be an integer ({_range_text(m)})")
    elif tp is float:
        if isinstance(value, str) and value.strip().lower() in ("inf", "+inf", "infinity"):
            value = math.inf
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise SceneError(f"{key} = {value!r} must be a number ({_range_text(m)})")
        value = float(value)
        if math.isnan(value):
            raise SceneError(f"{key} = nan is outside the valid range {_range_text(m)} ({m.get('unit')})")
        if math.isinf(value) and not m.get("inf_ok"):
            raise SceneError(f"{key} = {value!r} must be finite: valid range {_range_text(m)} ({m.get('unit')})")
    elif tp is str:
        if not isinstance(value, str):
            raise SceneError(f"{key} = {value!r} must be a string")
        return value
    lo, hi = m.get("lo"), m.get("hi")
    if lo is not None and (value < lo or (m.get("lo_open") and value == lo)):
        raise SceneError(f"{key} = {value!r} is outside the valid range {_range_text(m)} ({m.get('unit')})")
    if hi is not None and (value > hi or (m.get("hi_open") and value == hi)):
        raise SceneError(f"{key} = {value!r} is outside the valid range {_range_text(m)} ({m.get('unit')})")
    return value


def _check_sections(scene) -> None:
    """Type- and range-check every field of every section (as the TOML loader does)."""
    for name, cls in _SECTIONS.items():
        sec = getattr(scene, name)
        if not isinstance(sec, cls):
            raise SceneError(f"[{name}] must be a {cls.__name__}, got {sec!r}")
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            _convert(f"{name}.{f.name}", hints[f.name], getattr(sec, f.name), f.metadata)


def _section(name: str, cls, table) -> Any:
    if not isinstance(table, dict):
        raise SceneError(f"[{name}] must be a table, got {table!r}")
    hints = typing.get_type_hints(cls)
    fields = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for key, value in table.items():
        if key not in fields:
            raise SceneError(f"{name}.{key} is not a known key{closest_key(f'{name}.{key}')}; valid keys of [{name}]: "
                             f"{', '.join(fields)}")
        kwargs[key] = _convert(f"{name}.{key}", hints[key], value, fields[key].metadata)
    try:
        return cls(**kwargs)
    except SceneError:
        raise
    except ValueError as exc:
        raise SceneError(f"[{name}]: {exc}") from None


def scene_from_dict(data: dict) -> Scene:
    """Validate a raw table (as read from TOML) into a :class:`Scene`."""
    data = dict(data)
    description = data.pop("description", "")
    if not isinstance(description, str):
        raise SceneError(f"description = {description!r} must be a string")
    ext = {k: data.pop(k) for k in list(data) if k in EXTENSION_SECTIONS}
    if "dsmc" in ext:
        _section("dsmc", DSMCSettings, ext["dsmc"])  # refuse a bad [dsmc] before any run
    if "drive" in ext:
        _section("drive", DriveSettings, ext["drive"])  # refuse a bad [drive] before any run
    if "walls" in ext:
        _section("walls", Walls, ext["walls"])  # refuse a bad [walls] before any run (domain checks: Scene)
    _check_level_sections(ext)  # [model] and [kinetic] (kinetic-model level), defined at the end
    unknown = [k for k in data if k not in _SECTIONS]
    if unknown:
        raise SceneError(
            f"{unknown[0]} is not a known section{closest_key(unknown[0])}; valid sections: {', '.join(_SECTIONS)}, "
            f"{', '.join(EXTENSION_SECTIONS)}"
        )
    parts = {name: _section(name, cls, data.get(name, {})) for name, cls in _SECTIONS.items()}
    try:
        scene = Scene(**parts, extensions=ext, description=description)
    except SceneError:
        raise
    except ValueError as exc:
        raise SceneError(str(exc)) from None
    if "drive" in ext:
        drive_settings(scene)  # the drive's own cross-checks (dimension, initial state)
    return scene


def scene_keys() -> list[str]:
    """Every ``section.key`` a scene accepts (the ``[dsmc]`` keys included)."""
    secs = dict(_SECTIONS, dsmc=DSMCSettings)
    return [f"{name}.{f.name}" for name, cls in secs.items() for f in dataclasses.fields(cls)]


def scene_sections() -> dict:
    """Every scene section and the dataclass that validates it, in file order (the generic ones, then the
    extension sections: ``[dsmc]``, ``[drive]``, ``[walls]``, ``[model]``, ``[kinetic]``)."""
    return dict(_SECTIONS, dsmc=DSMCSettings, drive=DriveSettings, walls=Walls, model=ModelSettings,
                kinetic=KineticSettings)


def key_table(sections=None) -> list[dict]:
    """One row per scene key, from the definitions the loader enforces: ``key``, ``unit``, ``default``, ``valid``
    (the numeric range, or the values of a choice) and ``doc``.  ``sections``: names to keep (default: all)."""
    rows = []
    for name, cls in scene_sections().items():
        if sections and name not in sections:
            continue
        hints = typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            m, tp = f.metadata, hints[f.name]
            default = f.default if f.default is not dataclasses.MISSING else f.default_factory()
            inner = typing.get_args(tp)[0] if typing.get_origin(tp) is tuple else tp
            if isinstance(inner, type) and issubclass(inner, enum.Enum):
                valid = " | ".join(e.value for e in inner)
            elif inner in (int, float) and (m.get("lo") is not None or m.get("hi") is not None):
                valid = _range_text(m) + (" (inf allowed)" if m.get("inf_ok") else "")
            elif inner is bool:
                valid = "true | false"
            else:
                valid = ""
            rows.append({"key": f"{name}.{f.name}", "unit": m.get("unit", ""), "default": _toml_value(default),
                         "valid": valid, "doc": m.get("doc", "")})
    return rows


def closest_key(name: str) -> str:
    """`` (did you mean section.key?)`` for a misspelt dotted or bare key or section, or ``""`` (difflib).

    ``section.key`` of a known section: the closest key of that section; otherwise (a bare word,
    an unknown section) the closest key of any section by its own name, or the closest section.
    """
    import difflib

    keys = scene_keys()
    sections = list(_SECTIONS) + list(EXTENSION_SECTIONS)
    section, dot, leaf = name.rpartition(".")
    if dot and section in sections:
        pool = {k.split(".", 1)[1]: k for k in keys if k.split(".", 1)[0] == section}
    else:
        pool = {k.split(".", 1)[1]: k for k in keys}
        leaf = name.rsplit(".", 1)[-1] if dot else name
    near = difflib.get_close_matches(leaf, list(pool), n=1, cutoff=0.6)
    got = pool[near[0]] if near else None
    if got is None and not dot:
        near = difflib.get_close_matches(name, sections, n=1, cutoff=0.7)
        got = f"[{near[0]}]" if near else None
    return f" (did you mean {got}?)" if got and got != name else ""


def _parse_value(text: str):
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text  # a bare word: a string


def apply_overrides(data: dict, overrides: list[str] | tuple[str, ...]) -> dict:
    """Apply ``section.key=value`` overrides (value in TOML syntax; bare words are strings)."""
    data = {k: (dict(v) if isinstance(v, dict) else v) for k, v in data.items()}
    for item in overrides:
        key, sep, text = item.partition("=")
        key = key.strip()
        if not sep or "." not in key:
            raise SceneError(f"override {item!r} must look like section.key=value (e.g. domain.cells=64)")
        section, _, name = key.partition(".")
        if section not in _SECTIONS and section not in EXTENSION_SECTIONS:
            raise SceneError(f"override {item!r}: {section} is not a known section{closest_key(key)}; valid: "
                             f"{', '.join(_SECTIONS)}")
        data.setdefault(section, {})[name] = _parse_value(text.strip())
    return data


def parse_scene(text: str, overrides=()) -> Scene:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SceneError(f"case file is not valid TOML: {exc}") from None
    return scene_from_dict(apply_overrides(data, list(overrides)))


def packaged_case(name: str) -> str:
    """Text of a case shipped in ``granhydro.cases``."""
    return resources.files("granhydro.cases").joinpath(name).read_text(encoding="utf-8")


def load_scene(path: str | Path | None = None, overrides=()) -> Scene:
    """Load a case file (``None``: the packaged default cluster scene) with overrides."""
    if path is None:
        return parse_scene(packaged_case(DEFAULT_CASE), overrides)
    p = Path(path)
    if not p.exists():
        try:  # a packaged case by name
            return parse_scene(packaged_case(p.name), overrides)
        except (FileNotFoundError, OSError):
            raise FileNotFoundError(f"case file {str(path)!r} does not exist") from None
    return parse_scene(p.read_text(encoding="utf-8"), overrides)


def _toml_value(v) -> str:
    if isinstance(v, enum.Enum):
        v = v.value
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        if math.isnan(v):
            return "nan"
        return repr(v)
    if isinstance(v, int):
        return str(v)
    return '"' + str(v).replace("\\", "\\\\").replace('"', '\\"') + '"'


def scene_to_toml(scene: Scene, header: str = "") -> str:
    """The resolved scene as TOML (every key, defaults included); round-trips through :func:`parse_scene`."""
    lines = [f"# {h}" for h in header.splitlines()] if header else []
    if scene.description:
        lines.append(f"description = {_toml_value(scene.description)}")
    for name in _SECTIONS:
        sec = getattr(scene, name)
        lines.append(f"\n[{name}]")
        for f in dataclasses.fields(sec):
            unit = f.metadata.get("unit", "")
            lines.append(f"{f.name} = {_toml_value(getattr(sec, f.name))}  # {unit}")
    for name, table in scene.extensions.items():
        lines.append(f"\n[{name}]")
        for k, v in table.items():
            lines.append(f"{k} = {_toml_value(v)}")
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------------------------
# [drive]: driven scenes (granhydro.driven; docs/cases.md "Driven scenes")
# --------------------------------------------------------------------------------------------
class DriveKind(str, enum.Enum):
    UNIFORM_SHEAR = "uniform_shear"  # U = (a y, 0, 0), Lees-Edwards; homogeneous in the sheared frame


@dataclass(frozen=True)
class DriveSettings:
    """The ``[drive]`` section: a driven scene (absent: the freely cooling gas).

    ``uniform_shear`` needs ``domain.dimension = 0`` and ``initial.kind = "hcs"`` (a Maxwellian at
    ``material.T0``, zero flow in the sheared frame).  The clock of a driven scene is
    ``s = nu(n, T0) t`` (``stop.scaled_time``), in physical variables (no HCS scaling).
    """

    kind: DriveKind = field(default=DriveKind.UNIFORM_SHEAR, metadata=_meta("-", doc="uniform_shear"))
    shear_rate: float = field(default=0.5, metadata=_meta("nu(n, T0) (a / nu at the initial temperature)", 0.0, 10.0, lo_open=True, doc="shear rate a* = a / nu(n, T0)"))
    thermostat: bool = field(default=False, metadata=_meta("-", doc="keep T = T0 (Gaussian thermostat): the elastic gas has no steady state otherwise"))


def drive_settings(scene: "Scene") -> "DriveSettings | None":
    """The validated ``[drive]`` section of a scene, or None for an undriven scene."""
    if "drive" not in scene.extensions:
        return None
    cfg = _section("drive", DriveSettings, scene.extensions["drive"])
    if cfg.kind is DriveKind.UNIFORM_SHEAR:
        if scene.domain.dimension != 0:
            raise SceneError(f"domain.dimension = {scene.domain.dimension} is outside the valid range for "
                             "drive.kind = 'uniform_shear': 0 (homogeneous in the sheared frame)")
        if scene.initial.kind is not InitialKind.HCS:
            raise SceneError(f"initial.kind = {scene.initial.kind.value!r} is not valid for drive.kind = 'uniform_shear': "
                             "valid: hcs (a Maxwellian at material.T0)")
        if scene.numerics.variables is not Variables.PHYSICAL:
            raise SceneError(f"numerics.variables = {scene.numerics.variables.value!r} is not valid for drive.kind = "
                             "'uniform_shear' (T goes to a steady value, no HCS scaling): valid: physical")
    return cfg


# --------------------------------------------------------------------------------------------
# [walls]: non-periodic axes, wall conditions and gravity (granhydro.walls, docs/walls.md)
# --------------------------------------------------------------------------------------------
class WallKind(str, enum.Enum):
    """What bounds one side of an axis (both sides of an axis are periodic or both are walls)."""

    PERIODIC = "periodic"  # no wall: the axis wraps
    SPECULAR = "specular"  # elastic smooth wall: U_n = 0, no shear stress, no heat flux
    NO_SLIP = "no_slip"  # U = 0, no heat flux
    THERMAL = "thermal"  # diffuse wall at T_w: U = 0, T = T_w (no temperature jump)


@dataclass(frozen=True)
class Walls:
    """The ``[walls]`` section: per side of each resolved axis, a wall kind; gravity.

    The hydrodynamic wall solver (:mod:`granhydro.walls`, ``domain.dimension`` 1 or 2, physical
    variables) and the DSMC (:mod:`dsmc.walls`, ``dsmc run``) run a scene with this section.  Gravity ``g`` points along ``-gravity_axis``; it needs a
    wall at the low side of that axis (the floor).
    """

    x_lo: WallKind = field(default=WallKind.PERIODIC, metadata=_meta("-", doc="periodic | specular | no_slip | thermal"))
    x_hi: WallKind = field(default=WallKind.PERIODIC, metadata=_meta("-", doc="periodic | specular | no_slip | thermal"))
    y_lo: WallKind = field(default=WallKind.PERIODIC, metadata=_meta("-", doc="periodic | specular | no_slip | thermal"))
    y_hi: WallKind = field(default=WallKind.PERIODIC, metadata=_meta("-", doc="periodic | specular | no_slip | thermal"))
    T_w: float = field(default=1.0, metadata=_meta("eps (energy unit)", 0.0, 1e100, lo_open=True, doc="temperature of every thermal wall"))
    gravity: float = field(default=0.0, metadata=_meta("eps/sigma (m g)", 0.0, 1e100, doc="gravitational acceleration m g (0: none)"))
    gravity_axis: str = field(default="x", metadata=_meta("-", doc="gravity points along -axis (x, y); the floor is that axis' lo wall"))
    temperature_jump: bool = field(default=False, metadata=_meta("-", doc="hydro model of thermal walls: false: T = T_w at the wall; true: the first-order (Smoluchowski) temperature jump T - T_w = -sqrt(2 pi) q_in / (4 n sqrt(T)) (docs/walls.md); the DSMC wall is the same diffuse wall either way"))

    def __post_init__(self):
        if self.gravity_axis not in ("x", "y"):
            raise SceneError(f"walls.gravity_axis = {self.gravity_axis!r} is not one of x, y")

    def kinds(self, axis: int) -> tuple[WallKind, WallKind]:
        a = "xy"[axis]
        return getattr(self, f"{a}_lo"), getattr(self, f"{a}_hi")

    def periodic(self, axis: int) -> bool:
        return self.kinds(axis)[0] is WallKind.PERIODIC

    def check_domain(self, scene) -> None:
        """Refuse walls that the domain cannot hold (before any work)."""
        d = scene.domain.dimension
        for a in range(2):
            lo, hi = self.kinds(a)
            ax = "xy"[a]
            if (lo is WallKind.PERIODIC) != (hi is WallKind.PERIODIC):
                per, wal = (f"{ax}_lo", f"{ax}_hi") if lo is WallKind.PERIODIC else (f"{ax}_hi", f"{ax}_lo")
                raise SceneError(f"walls.{wal} = {getattr(self, wal).value!r} puts a wall on axis {ax}, which is also periodic "
                                 f"(walls.{per} = 'periodic'); valid: both sides periodic or both walls")
            if lo is not WallKind.PERIODIC and a >= d:
                raise SceneError(f"walls.{ax}_lo = {lo.value!r}: axis {ax} is not resolved in a domain.dimension = {d} "
                                 "domain; valid: walls on resolved axes only")
        if all(self.periodic(a) for a in range(max(d, 1))):
            raise SceneError("[walls] has no wall (every resolved side is 'periodic'); valid: at least one axis with walls, "
                             "or no [walls] section")
        if not 1 <= d <= 2:
            raise SceneError(f"domain.dimension = {d} with [walls]: the wall solver is 1D or 2D; valid range 1 <= dimension <= 2")
        g_ax = "xy".index(self.gravity_axis)
        if self.gravity > 0 and (g_ax >= d or self.periodic(g_ax)):
            raise SceneError(f"walls.gravity = {self.gravity!r} along -{self.gravity_axis} has no floor (walls.{self.gravity_axis}_lo = "
                             f"'periodic' or axis not resolved); valid: a wall at {self.gravity_axis}_lo, or gravity = 0")
        if scene.numerics.variables is not Variables.PHYSICAL:
            raise SceneError(f"numerics.variables = {scene.numerics.variables.value!r} with [walls]: a driven scene has no "
                             "HCS frame; valid: 'physical'")
        if scene.numerics.time_scheme not in (TimeScheme.FIPY_IMEX, TimeScheme.FIPY_EULER):
            raise SceneError(f"numerics.time_scheme = {scene.numerics.time_scheme.value!r} with [walls]: the wall solver is "
                             "FiPy IMEX; valid: 'fipy_imex', 'fipy_euler'")
        if scene.initial.kind is not InitialKind.HCS:
            raise SceneError(f"initial.kind = {scene.initial.kind.value!r} with [walls]: a wall scene starts uniform at T0; "
                             "valid: 'hcs'")


# --------------------------------------------------------------------------------------------
# the model level and the kinetic-model level's settings (granhydro.kinetic; docs/cases.md)
# --------------------------------------------------------------------------------------------
class Level(str, enum.Enum):
    HYDRO = "hydro"  # Navier-Stokes hydrodynamics (granhydro.solver)
    KINETIC = "kinetic"  # the kinetic model of section 5, eq. (35), discrete velocities (granhydro.kinetic)


class KineticFlux(str, enum.Enum):
    UPWIND = "upwind"  # first-order upwind finite-volume flux in x
    FROMM = "fromm"  # Fromm's linear second-order upwind flux (centred slope, no limiter)


@dataclass(frozen=True)
class ModelSettings:
    """The ``[model]`` section: which level solves the scene."""

    level: Level = field(default=Level.HYDRO, metadata=_meta("-", doc="hydro | kinetic"))


@dataclass(frozen=True)
class KineticSettings:
    """The ``[kinetic]`` section: the discrete-velocity grid and step of the kinetic-model level."""

    nodes: int = field(default=24, metadata=_meta("-", 8, 256, doc="velocity nodes per resolved component"))
    cutoff: float = field(default=4.5, metadata=_meta("v0_H", 2.0, 12.0, doc="velocity cut-off: nodes on [-cutoff, cutoff] v0_H"))
    flux: KineticFlux = field(default=KineticFlux.FROMM, metadata=_meta("-", doc="upwind | fromm (finite-volume flux in x)"))
    cfl: float = field(default=0.5, metadata=_meta("1", 0.0, 1.0, lo_open=True, doc="dt <= cfl dx / cutoff (and the velocity-space limit)"))
    collision_dt: float = field(default=0.25, metadata=_meta("mean free times", 0.0, None, lo_open=True, doc="dt <= collision_dt / max nu (accuracy only: the relaxation is implicit)", inf_ok=True))
    moment_tolerance: float = field(default=1e-6, metadata=_meta("1 (relative)", 1e-15, 0.1, doc="largest discrete-moment error of the Maxwellians the scene will hold, checked before the run"))
    distribution_cells: tuple[int, ...] = field(default=(0,), metadata=_meta("-", 0, None, doc="cells whose velocity distribution is written (CSV, plot)"))


def model_settings(scene: "Scene") -> ModelSettings:
    """The validated ``[model]`` section (defaults when absent)."""
    return _section("model", ModelSettings, scene.extensions.get("model", {}))


def kinetic_settings(scene: "Scene") -> KineticSettings:
    """The validated ``[kinetic]`` section (defaults when absent)."""
    return _section("kinetic", KineticSettings, scene.extensions.get("kinetic", {}))


def _check_level_sections(ext: dict) -> None:
    if "model" in ext:
        _section("model", ModelSettings, ext["model"])
    if "kinetic" in ext:
        _section("kinetic", KineticSettings, ext["kinetic"])
