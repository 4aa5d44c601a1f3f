"""Vessel motions from a wave record and the net heave at the winch (paper eqs. 5-6).

The wave record is transformed with an FFT, each DOF's RAO multiplies its spectrum, and the
inverse FFT returns the time history (the conjugate mirror above Nyquist is implicit in
``numpy.fft.irfft``). The net heave at the winch combines the three DOFs (eq. 6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ahc_env._validation import require_finite, require_in_range, require_positive
from ahc_env.sea.record import SampledSignal
from ahc_env.sea.spectra import SeaState
from ahc_env.sea.waves import draw_components, grid_size, synthesize_elevation
from ahc_env.vessel.rao import RaoTable


@dataclass(frozen=True)
class CraneGeometry:
    """Where the winch's rope leaves the crane, in the ship's body frame (paper Fig. 4).

    Parameters
    ----------
    x_m, y_m : float
        Crane pedestal position from midship (fwd +) and centreline (port +), m.
    slew_deg : float
        Slewing angle of the boom from the ship's x axis, deg.
    boom_length_m : float
        Horizontal reach of the boom, m.

    Defaults are the study's: (-1.5 m, 2 m), 73 deg, 3 m.
    """

    x_m: float = -1.5
    y_m: float = 2.0
    slew_deg: float = 73.0
    boom_length_m: float = 3.0

    def __post_init__(self) -> None:
        require_finite("x_m", self.x_m)
        require_finite("y_m", self.y_m)
        require_in_range("slew_deg", self.slew_deg, -360.0, 360.0, "deg")
        require_in_range("boom_length_m", self.boom_length_m, 0.0, 1e3, "m")

    @property
    def lever_x_m(self) -> float:
        """Longitudinal position of the rope's suspension point, ``x_c + l cos(beta_s)``, m."""
        return self.x_m + self.boom_length_m * math.cos(math.radians(self.slew_deg))

    @property
    def lever_y_m(self) -> float:
        """Transverse position of the rope's suspension point, ``y_c + l sin(beta_s)``, m."""
        return self.y_m + self.boom_length_m * math.sin(math.radians(self.slew_deg))

    def net_heave_transfer(self, heave: np.ndarray, roll: np.ndarray, pitch: np.ndarray) -> np.ndarray:
        """Eq. 6 in the frequency domain: ``H3 + y H4 - x H5`` (m/m)."""
        return heave + self.lever_y_m * roll - self.lever_x_m * pitch


@dataclass(frozen=True)
class VesselMotion:
    """Time histories of one realisation, sampled at ``t = t0 + k dt``.

    Attributes
    ----------
    wave : SampledSignal
        Wave elevation at the body origin, m.
    heave : SampledSignal
        Heave eta3, m.
    roll, pitch : SampledSignal
        Roll eta4 and pitch eta5, rad.
    net_heave : SampledSignal
        Net vertical motion at the crane tip, ``z_winch`` (eq. 6), m.
    """

    wave: SampledSignal
    heave: SampledSignal
    roll: SampledSignal
    pitch: SampledSignal
    net_heave: SampledSignal


def vessel_motion(
    wave_m: np.ndarray,
    dt_s: float,
    rao: RaoTable,
    heading_deg: float,
    crane: CraneGeometry | None = None,
) -> VesselMotion:
    """Heave, roll, pitch and net heave from a sampled wave record (eqs. 5-6).

    Parameters
    ----------
    wave_m : ndarray
        Wave elevation samples at the body origin, m, spacing ``dt_s``.
    dt_s : float
        Sample spacing, s.
    rao : RaoTable
        Vessel RAOs.
    heading_deg : float
        Wave heading (180 = head seas), deg.
    crane : CraneGeometry, optional
        Winch position; the study's by default.
    """
    require_positive("dt_s", dt_s, "s")
    wave = np.asarray(wave_m, dtype=float)
    if wave.ndim != 1 or wave.size < 4 or not np.all(np.isfinite(wave)):
        raise ValueError("wave_m must be a finite 1-D array of at least 4 samples")
    crane = crane or CraneGeometry()
    n = wave.size
    omega = 2 * np.pi * np.fft.rfftfreq(n, dt_s)
    spectrum = np.fft.rfft(wave)
    h = rao.transfer(omega, heading_deg)
    h["net_heave"] = crane.net_heave_transfer(h["heave"], h["roll"], h["pitch"])
    signals = {dof: SampledSignal(np.fft.irfft(spectrum * h[dof], n), dt_s) for dof in h}
    return VesselMotion(wave=SampledSignal(wave, dt_s), **signals)


def expected_net_heave_rms(
    rao: RaoTable, sea: SeaState, heading_deg: float, crane: CraneGeometry | None = None,
    n_points: int = 20001,
) -> float:
    """Spectral rms of net heave, ``sqrt(integral |H_winch|^2 S dw)`` over the table's band, m."""
    crane = crane or CraneGeometry()
    w = np.linspace(rao.omega_rad_s[0], rao.omega_rad_s[-1], n_points)
    h = rao.transfer(w, heading_deg)
    transfer = crane.net_heave_transfer(h["heave"], h["roll"], h["pitch"])
    return math.sqrt(float(np.trapezoid(np.abs(transfer) ** 2 * sea.spectrum(w), w)))


def simulate_vessel_motion(
    sea: SeaState,
    heading_deg: float,
    duration_s: float,
    rng: np.random.Generator,
    rao: RaoTable,
    dt_s: float = 0.1,
    crane: CraneGeometry | None = None,
    n_components: int | None = None,
) -> VesselMotion:
    """One realisation of the study's pipeline: eqs. 2-4 for the waves, then eqs. 5-6.

    Parameters
    ----------
    sea : SeaState
        Wave spectrum.
    heading_deg : float
        Wave heading, deg (180 = head seas).
    duration_s, dt_s : float
        Record length and sample spacing, s; ``duration_s / dt_s`` must be whole. The study's
        record is 10000 s at 0.1 s.
    rng : numpy.random.Generator
        Source of the phases and frequency jitters.
    rao : RaoTable
        Vessel RAOs (:func:`ahc_env.vessel.kcs_rao` for the shipped KCS table).
    crane : CraneGeometry, optional
        Winch position; the study's by default.
    n_components : int, optional
        Number of wave components; the study's ``duration / dt + 1`` by default.
    """
    n_steps = grid_size(duration_s, dt_s)
    components = draw_components(sea, duration_s, rng, n_components or n_steps + 1)
    return vessel_motion(synthesize_elevation(components, dt_s), dt_s, rao, heading_deg, crane)
