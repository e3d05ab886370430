"""Open ground station for autonomous drone cinematography (Galvane et al., 2016).

PSL sentences -> exact shot specifications -> camera placements on the sphere (one
subject) or the toric manifold (two subjects); later: transitions in framing space,
steering, state-space control and MAVLink to any rotary-wing autopilot.
"""

from pathlib import Path as _Path

__version__ = "0.1.0"

# Installed, drivers/, mocap/, fakes/ and config/ are subpackages (groundstation.drivers,
# ..., groundstation.defaults: pyproject.toml's package-dir). Run from a checkout (its root
# on sys.path, as `python -m pytest` or `python -m groundstation` there), this package is
# the tree's groundstation/ folder and those folders are its siblings: the checkout root is
# added to the package's search path so the same names resolve to them.
_checkout = _Path(__file__).resolve().parent.parent
if (_checkout / "pyproject.toml").is_file() and (_checkout / "drivers" / "__init__.py").is_file():
    __path__.append(str(_checkout))  # type: ignore[name-defined]
