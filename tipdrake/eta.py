"""eta, the safety margin: the push retracts once the force has fallen to eta * F_max.

Its default and its one range check live here, so that every command, scenario and log
reader agrees on what an eta is: a sidecar with an eta that a command would refuse is
refused on reading too. (The floor the theta* watchdog needs for an object is a different
matter: tipdrake.control.safety_envelope.eta_floor.)
"""

DEFAULT_ETA = 0.1


def validate_eta(eta: float, where: str = "eta") -> float:
    """eta as a float in (0, 1), or ValueError naming `where`."""
    try:
        value = float(eta)
    except (TypeError, ValueError):
        raise ValueError(f"{where} {eta!r}: not a number") from None
    if not 0.0 < value < 1.0:
        raise ValueError(f"{where} {eta!r}: must be between 0 and 1 (exclusive)")
    return value
