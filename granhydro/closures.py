"""Kinetic-model closures for smooth inelastic hard spheres.

Everything here is a pure, vectorised function of the local state
``(n, T, alpha)`` and a named contact-value closure, in code units
``m = sigma = k_B = 1`` (see docs/theory.md, sections 0 and 8; equation numbers are
those of Brey, Dufty & Santos, J. Stat. Phys. 87, 1051 (1997)).

Quantities and units (code units):

=========  ==========================================  =====================
name       meaning                                     unit
=========  ==========================================  =====================
n          number density                              sigma^-3
T          granular temperature                        m sigma^2 / tau^2
alpha      coefficient of normal restitution, (0, 1]   1
phi        solid fraction pi n sigma^3 / 6             1
chi        pair correlation at contact g_e(phi)        1
p          hydrostatic pressure, eq. (38)              m / (sigma tau^2)
zeta       cooling rate, eq. (33) with f_l             1 / tau
nu         kinetic-model collision frequency           1 / tau
eta        shear viscosity, eq. (40)                   m / (sigma tau)
kappa      bulk viscosity, eq. (43)                    m / (sigma tau)
lam        thermal conductivity, eq. (41)              1 / (sigma tau)
mu         density-gradient heat coefficient, (42)    sigma^2 m / tau^3
=========  ==========================================  =====================

(``mu`` multiplies ``grad n`` in ``q = -lam grad T - mu grad n``, so
``mu * grad n`` has the unit of an energy flux.)  ``tau`` is the time unit
``sigma sqrt(m / (k_B T_ref))`` of whatever reference temperature the caller
uses; every coefficient scales with ``sqrt(T)`` as it must for hard spheres.

Out-of-range input never extrapolates silently: :class:`ValueError` names
the parameter, the offending value and the valid range.
"""
from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import numpy as np

__all__ = [
    "C_KINETIC_MODEL",
    "ContactClosure",
    "Closure",
    "Transport",
    "get_closure",
    "phi_from_n",
    "n_from_phi",
    "chi",
    "dlnchi_dlnn",
    "check_alpha",
    "check_state",
    "pressure",
    "pressure_derivatives",
    "zeta",
    "cooling_power",
    "nu",
    "collision_frequency",
    "eta",
    "kappa",
    "lam",
    "mu",
    "transport",
    "zeta_u",
]

from .transport import TransportSet, get_transport
from .transport.kinetic_model import C_KINETIC_MODEL  # noqa: F401  (re-exported)

SQRT_PI = math.sqrt(math.pi)


class ContactClosure(str, enum.Enum):
    """Named closures for the pair correlation at contact, ``chi(phi)``."""

    #: Carnahan-Starling fluid branch, ``(1 - phi/2) / (1 - phi)^3``.
    CARNAHAN_STARLING = "carnahan_starling"
    #: Torquato (1995): Carnahan-Starling below freezing (phi_f = 0.49) and
    #: ``chi_CS(phi_f) (phi_c - phi_f) / (phi_c - phi)`` above, diverging at
    #: random close packing phi_c = 0.64.  Meant for dense states.
    TORQUATO = "torquato"
    #: Ma & Ahmadi (1986) fit, diverging at phi_max = 0.64356.  Meant for dense states.
    MA_AHMADI = "ma_ahmadi"
    #: Boltzmann (dilute) limit: chi = 1 and no collisional transfer at all.
    BOLTZMANN = "boltzmann"


# (default upper phi, hard ceiling on phi_max, one-line description of the range)
_RANGES: dict[ContactClosure, tuple[float, float, str]] = {
    ContactClosure.CARNAHAN_STARLING: (
        0.49,
        0.55,
        "fluid branch; trustworthy below freezing (0.49), metastable up to 0.55",
    ),
    ContactClosure.TORQUATO: (0.60, 0.63, "dense fluid up to near random close packing (0.64)"),
    ContactClosure.MA_AHMADI: (0.60, 0.63, "dense fluid up to near its packing limit (0.64356)"),
    ContactClosure.BOLTZMANN: (
        0.05,
        0.1,
        "dilute gas only: the neglected collisional transfer is ~2(1+alpha) phi of p",
    ),
}

_PHI_F = 0.49  # Torquato freezing point
_PHI_C = 0.64  # Torquato random close packing
_MA_PHI_MAX = 0.64356


@dataclass(frozen=True)
class Closure:
    """A contact-value closure with its stated range of validity ``0 < phi <= phi_max``."""

    kind: ContactClosure = ContactClosure.CARNAHAN_STARLING
    phi_max: float = field(default=float("nan"))

    def __post_init__(self) -> None:
        kind = ContactClosure(self.kind)
        object.__setattr__(self, "kind", kind)
        default, ceiling, _ = _RANGES[kind]
        phi_max = default if math.isnan(self.phi_max) else float(self.phi_max)
        if not (0.0 < phi_max <= ceiling):
            raise ValueError(
                f"closure.phi_max = {phi_max!r} is outside the valid range (0, {ceiling}] "
                f"for the {kind.value} closure ({_RANGES[kind][2]})"
            )
        object.__setattr__(self, "phi_max", phi_max)

    @property
    def name(self) -> str:
        return self.kind.value

    @property
    def collisional_transfer(self) -> bool:
        """False for the Boltzmann limit, which models no collisional transfer."""
        return self.kind is not ContactClosure.BOLTZMANN

    @property
    def valid_range(self) -> str:
        return f"0 < phi <= {self.phi_max} ({_RANGES[self.kind][2]})"

    # --- chi and its logarithmic derivative ------------------------------------------
    def chi(self, phi):
        phi = np.asarray(phi, dtype=float)
        k = self.kind
        if k is ContactClosure.BOLTZMANN:
            return np.ones_like(phi)
        if k is ContactClosure.CARNAHAN_STARLING:
            return _chi_cs(phi)
        if k is ContactClosure.TORQUATO:
            dense = _chi_cs(_PHI_F) * (_PHI_C - _PHI_F) / (_PHI_C - np.minimum(phi, _PHI_C - 1e-12))
            return np.where(phi < _PHI_F, _chi_cs(np.minimum(phi, _PHI_F)), dense)
        if k is ContactClosure.MA_AHMADI:
            num = 1.0 + 2.5 * phi + 4.5904 * phi**2 + 4.515439 * phi**3
            return num / (1.0 - (phi / _MA_PHI_MAX) ** 3) ** 0.67802
        raise AssertionError(k)  # pragma: no cover

    def dlnchi_dlnphi(self, phi):
        """``d ln chi / d ln phi`` (= ``d ln chi / d ln n``), analytic."""
        phi = np.asarray(phi, dtype=float)
        k = self.kind
        if k is ContactClosure.BOLTZMANN:
            return np.zeros_like(phi)
        if k is ContactClosure.CARNAHAN_STARLING:
            return _dlnchi_cs(phi)
        if k is ContactClosure.TORQUATO:
            dense = phi / (_PHI_C - np.minimum(phi, _PHI_C - 1e-12))
            return np.where(phi < _PHI_F, _dlnchi_cs(np.minimum(phi, _PHI_F)), dense)
        if k is ContactClosure.MA_AHMADI:
            num = 1.0 + 2.5 * phi + 4.5904 * phi**2 + 4.515439 * phi**3
            dnum = 2.5 + 2 * 4.5904 * phi + 3 * 4.515439 * phi**2
            x3 = (phi / _MA_PHI_MAX) ** 3
            return phi * dnum / num + 0.67802 * 3.0 * x3 / (1.0 - x3)
        raise AssertionError(k)  # pragma: no cover

    def check_phi(self, phi, name: str = "phi"):
        """Raise ValueError unless every ``phi`` is finite and in ``(0, phi_max]``."""
        phi = np.asarray(phi, dtype=float)
        bad = ~np.isfinite(phi) | (phi <= 0.0) | (phi > self.phi_max)
        if np.any(bad):
            idx = np.unravel_index(int(np.argmax(bad)), phi.shape) if phi.ndim else ()
            val = phi[idx] if phi.ndim else phi.item()
            where = f" at index {tuple(int(i) for i in idx)}" if phi.ndim else ""
            raise ValueError(
                f"{name} = {float(val)!r}{where} is outside the valid range of the "
                f"{self.name} closure: {self.valid_range}"
            )
        return phi


def _chi_cs(phi):
    u = 1.0 - phi  # a product, not a power: the same floats in numpy and in the compiled kernels
    return (1.0 - 0.5 * phi) / (u * u * u)


def _dlnchi_cs(phi):
    return phi * (3.0 / (1.0 - phi) - 1.0 / (2.0 - phi))


def get_closure(closure: "Closure | ContactClosure | str | None" = None, phi_max: float | None = None) -> Closure:
    """Return a :class:`Closure` from a name, an enum member or a Closure."""
    if isinstance(closure, Closure):
        if phi_max is None:
            return closure
        return Closure(closure.kind, phi_max)
    if closure is None:
        closure = ContactClosure.CARNAHAN_STARLING
    try:
        kind = ContactClosure(closure)
    except ValueError:
        names = ", ".join(c.value for c in ContactClosure)
        raise ValueError(f"closure = {closure!r} is not a known closure; valid names: {names}") from None
    return Closure(kind, float("nan") if phi_max is None else phi_max)


# ---------------------------------------------------------------------------------------
# state helpers
# ---------------------------------------------------------------------------------------
def phi_from_n(n):
    """Solid fraction ``phi = pi n sigma^3 / 6``."""
    return (math.pi / 6.0) * np.asarray(n, dtype=float)


def n_from_phi(phi):
    """Number density ``n = 6 phi / (pi sigma^3)``."""
    return (6.0 / math.pi) * np.asarray(phi, dtype=float)


def check_alpha(alpha) -> float:
    """Return alpha as a float, or raise ValueError unless ``0 < alpha <= 1``."""
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise TypeError(f"alpha = {alpha!r} must be a number in the valid range 0 < alpha <= 1") from None
    if not (0.0 < a <= 1.0):
        raise ValueError(f"alpha = {a!r} is outside the valid range 0 < alpha <= 1")
    return a


def _check_positive(x, name: str):
    x = np.asarray(x, dtype=float)
    bad = ~np.isfinite(x) | (x <= 0.0)
    if np.any(bad):
        idx = np.unravel_index(int(np.argmax(bad)), x.shape) if x.ndim else ()
        val = x[idx] if x.ndim else x.item()
        where = f" at index {tuple(int(i) for i in idx)}" if x.ndim else ""
        raise ValueError(f"{name} = {float(val)!r}{where} is outside the valid range 0 < {name} < inf")
    return x


def check_state(n, T, alpha, closure=None):
    """Validate a state; return ``(n, T, alpha, closure)`` as arrays, float and Closure."""
    cl = get_closure(closure)
    a = check_alpha(alpha)
    n = _check_positive(n, "n")
    T = _check_positive(T, "T")
    cl.check_phi(phi_from_n(n))
    return n, T, a, cl


def chi(phi, closure=None):
    """Pair correlation at contact ``chi(phi)`` for the named closure (range-checked)."""
    cl = get_closure(closure)
    return cl.chi(cl.check_phi(phi))


def dlnchi_dlnn(phi, closure=None):
    """``d ln chi / d ln n`` at solid fraction ``phi`` (range-checked)."""
    cl = get_closure(closure)
    return cl.dlnchi_dlnphi(cl.check_phi(phi))


# ---------------------------------------------------------------------------------------
# pressure, cooling, collision frequency
# ---------------------------------------------------------------------------------------
def _coll(n, a, cl):
    """Collisional-transfer factor 2 (1 + alpha) phi chi of the pressure (0 if dilute)."""
    if not cl.collisional_transfer:
        return np.zeros_like(n)
    phi = phi_from_n(n)
    return 2.0 * (1.0 + a) * phi * cl.chi(phi)


def pressure(n, T, alpha, closure=None):
    """Hydrostatic pressure of eq. (38): ``p = n T [1 + 2 (1 + alpha) phi chi]``."""
    n, T, a, cl = check_state(n, T, alpha, closure)
    return n * T * (1.0 + _coll(n, a, cl))


def pressure_derivatives(n, T, alpha, closure=None):
    """``(dp/dn at fixed T, dp/dT at fixed n)``, analytic."""
    n, T, a, cl = check_state(n, T, alpha, closure)
    c = _coll(n, a, cl)
    g = cl.dlnchi_dlnphi(phi_from_n(n))
    return T * (1.0 + c * (2.0 + g)), n * (1.0 + c)


def zeta(n, T, alpha, closure=None, transport=None):
    """Cooling rate of the transport set (kinetic model: ``(4 sqrt(pi)/3)(1 - alpha^2) chi n sigma^2 sqrt(T/m)``)."""
    n, T, a, cl = check_state(n, T, alpha, closure)
    ts = get_transport(transport)
    if ts.kind.value == "kinetic_model":  # the historical expression, kept bit for bit
        return (4.0 * SQRT_PI / 3.0) * (1.0 - a * a) * cl.chi(phi_from_n(n)) * n * np.sqrt(T)
    return _arith(n, T, a, cl, ts)[1]


def cooling_power(n, T, alpha, closure=None, transport=None):
    """Energy sink of eq. (29): ``(1 - alpha^2) w = (3/2) n zeta T``."""
    return 1.5 * np.asarray(n, float) * zeta(n, T, alpha, closure, transport) * np.asarray(T, float)


def nu(n, T, closure=None, transport=None):
    """Collision frequency of the transport set, ``nu_coefficient n chi sigma^2 sqrt(T/m)``.

    Kinetic model: ``(16/(5c)) n chi sigma^2 sqrt(pi T/m)``; enskog: ``(16/5) n chi sigma^2 sqrt(pi T/m)``.
    """
    cl = get_closure(closure)
    ts = get_transport(transport)
    n = _check_positive(n, "n")
    T = _check_positive(T, "T")
    chi_ = cl.chi(cl.check_phi(phi_from_n(n)))
    if ts.kind.value == "kinetic_model":  # the historical expression, kept bit for bit
        return (16.0 / (5.0 * C_KINETIC_MODEL)) * n * chi_ * np.sqrt(math.pi * T)
    return ts.nu(n, chi_, T)


def collision_frequency(n, T, closure=None, transport=None):
    """Enskog collision frequency per particle for a Maxwellian, ``4 sqrt(pi) chi n sigma^2 sqrt(T/m)``.

    Equal to ``collisions_per_nu * nu`` of the set (``5c/4`` for the kinetic model); it is the clock
    of "collisions per particle".
    """
    ts = get_transport(transport)
    return ts.collisions_per_nu * nu(n, T, closure, ts) if ts.kind.value != "kinetic_model" else (
        (5.0 * C_KINETIC_MODEL / 4.0) * nu(n, T, closure))


def zeta_u(n, T, alpha, closure=None, transport=None):
    """First-order cooling coefficient ``zeta_U`` of the set (``zeta = zeta^(0) + zeta_U div U``; 0 if none)."""
    n, T, a, cl = check_state(n, T, alpha, closure)
    ts = get_transport(transport)
    ts.check_alpha(a)
    if ts.zeta_u is None:
        return np.zeros_like(n * T)
    phi = phi_from_n(n)
    return ts.zeta_u(n, T, a, cl.chi(phi), cl.dlnchi_dlnphi(phi), 1.0 if cl.collisional_transfer else 0.0) * np.ones_like(n * T)


def _arith(n, T, a, cl, ts):
    ts.check_alpha(a)
    phi = phi_from_n(n)
    return ts.arith(n, T, a, cl.chi(phi), cl.dlnchi_dlnphi(phi), 1.0 if cl.collisional_transfer else 0.0)


# ---------------------------------------------------------------------------------------
# transport coefficients (40)-(46)
# ---------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Transport:
    """All kinetic-model coefficients at one state (arrays broadcast like n and T)."""

    p: np.ndarray
    zeta: np.ndarray
    nu: np.ndarray
    eta: np.ndarray
    kappa: np.ndarray
    lam: np.ndarray
    mu: np.ndarray
    chi: np.ndarray


def transport(n, T, alpha, closure=None, transport: "TransportSet | str | None" = None) -> Transport:
    """Compute p, zeta, nu, eta, kappa, lam, mu and chi in one pass (validated).

    ``transport`` names the set (:func:`granhydro.transport.get_transport`; default
    ``kinetic_model``); the coefficients are its pure ``arith`` at the validated state.
    """
    ts = get_transport(transport)
    n, T, a, cl = check_state(n, T, alpha, closure)
    ts.check_alpha(a)
    phi = phi_from_n(n)
    if ts.phi_max < cl.phi_max:
        ts.check_phi(phi)
    chi_ = cl.chi(phi)
    g = cl.dlnchi_dlnphi(phi)
    transfer = 1.0 if cl.collisional_transfer else 0.0
    p_, zeta_, nu_, eta_, kappa_, lam_, mu_ = ts.arith(n, T, a, chi_, g, transfer)
    return Transport(p=p_, zeta=zeta_, nu=nu_, eta=eta_, kappa=kappa_, lam=lam_, mu=mu_, chi=chi_)


_transport_set_coefficients = transport  # the coefficient functions below take a ``transport`` argument


def eta(n, T, alpha, closure=None, transport=None):
    """Shear viscosity (kinetic model: eq. (40))."""
    return _transport_set_coefficients(n, T, alpha, closure, transport).eta


def kappa(n, T, alpha, closure=None, transport=None):
    """Bulk viscosity (kinetic model: ``(1 + alpha)/2 kappa_E``, eq. (43); 0 in the Boltzmann limit)."""
    return _transport_set_coefficients(n, T, alpha, closure, transport).kappa


def lam(n, T, alpha, closure=None, transport=None):
    """Thermal conductivity (kinetic model: eq. (41))."""
    return _transport_set_coefficients(n, T, alpha, closure, transport).lam


def mu(n, T, alpha, closure=None, transport=None):
    """Coefficient of the density gradient in the heat flux (kinetic model: eqs. (42), (46))."""
    return _transport_set_coefficients(n, T, alpha, closure, transport).mu
