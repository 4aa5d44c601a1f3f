"""Vessel response: RAO tables, the shipped KCS table, and net heave at the winch (eqs. 5-6)."""

from __future__ import annotations

from functools import lru_cache
from importlib import resources

from ahc_env.vessel.motion import (
    CraneGeometry,
    VesselMotion,
    expected_net_heave_rms,
    simulate_vessel_motion,
    vessel_motion,
)
from ahc_env.vessel.rao import RaoTable, from_capytaine, read_rao_csv, write_rao_csv

__all__ = [
    "CraneGeometry", "RaoTable", "VesselMotion", "expected_net_heave_rms", "from_capytaine",
    "kcs_rao", "read_rao_csv", "simulate_vessel_motion", "vessel_motion", "write_rao_csv",
]

#: The shipped table, computed by the project with Capytaine (``ahc_env.vessel.hydro``).
KCS_RAO_FILE = "kcs_rao.csv"


@lru_cache(maxsize=1)
def kcs_rao() -> RaoTable:
    """The KCS RAO table that ships with the package (zero speed, headings 0-180 deg)."""
    with resources.as_file(resources.files("ahc_env.vessel") / "data" / KCS_RAO_FILE) as path:
        return read_rao_csv(path)
