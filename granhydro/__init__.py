"""granhydro: rapid granular flow from kinetic theory (Brey, Dufty & Santos 1997)."""

__version__ = "0.1.0"
