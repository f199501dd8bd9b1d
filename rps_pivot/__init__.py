"""Pivot-based collective coverage (Luo, Bae, Min) for the Robotarium.

Submodules are imported explicitly (``from rps_pivot import geometry``); nothing is loaded here.
"""

__version__ = "0.1.0"

__all__ = ["__version__"]
