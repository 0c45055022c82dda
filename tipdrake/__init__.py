"""tipdrake: center-of-mass height, mass and toppling angle from one safe tipping push."""

__version__ = "0.1.0"
