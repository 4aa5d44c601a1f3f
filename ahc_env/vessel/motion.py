"""Vessel motions from a wave record and the net heave at the winch (paper eqs. 5-6).

The wave record is transformed with an FFT, each DOF's RAO multiplies its spectrum, and the
inverse FFT returns the time history (the conjugate mirror above Nyquist is implicit in
``numpy.fft.irfft``). The net heave at the winch combines the three DOFs (eq. 6).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ahc_env.validation import require_finite, require_in_range, require_positive
from ahc_env.sea.record import SampledSignal
from ahc_env.sea.spectra import SeaState
from ahc_env.sea.spreading import direction_bins, draw_directions, require_spreading
from ahc_env.sea.waves import WaveComponents, draw_components, grid_size, synthesize_elevation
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
    spreading_s: float | None = None,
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
    spreading_s : float, optional
        cos-2s spreading parameter of a short-crested sea (:mod:`ahc_env.sea.spreading`);
        ``None`` (default) is the long-crested sea of the study, computed exactly as before.
        The phases and frequencies are drawn first either way, so a short-crested sea keeps the
        long-crested one's components and only adds their directions (drawn next from ``rng``).
    """
    spreading = require_spreading(spreading_s)
    n_steps = grid_size(duration_s, dt_s)
    components = draw_components(sea, duration_s, rng, n_components or n_steps + 1)
    if spreading is None:
        return vessel_motion(synthesize_elevation(components, dt_s), dt_s, rao, heading_deg, crane)
    directions = draw_directions(components.omega_rad_s.size, spreading, rng)
    return short_crested_motion(components, directions, dt_s, rao, heading_deg, crane)


def short_crested_motion(
    components: WaveComponents,
    directions_deg: np.ndarray,
    dt_s: float,
    rao: RaoTable,
    heading_deg: float,
    crane: CraneGeometry | None = None,
) -> VesselMotion:
    """Motions of a short-crested sea: each component through the RAO of its own direction.

    Component ``n`` of eq. 4 arrives from ``heading_deg + directions_deg[n]``; every DOF is
    ``sum_n A_n |H(w_n, beta_n)| cos(w_n t + phi_n + arg H(w_n, beta_n))``, synthesised exactly
    at ``t = k dt`` (:func:`~ahc_env.sea.waves.synthesize_elevation`), and the net heave follows
    eq. 6 per component. The elevation is that of the components at the body origin.
    """
    crane = crane or CraneGeometry()
    directions = np.asarray(directions_deg, dtype=float)
    if directions.shape != components.omega_rad_s.shape or not np.all(np.isfinite(directions)):
        raise ValueError("directions_deg must hold one finite direction per wave component")
    w = components.omega_rad_s
    h = {dof: np.zeros(w.size, dtype=complex) for dof in ("heave", "roll", "pitch")}
    bins, index = np.unique(directions, return_inverse=True)
    for j, direction in enumerate(bins):
        sel = index == j
        at = transfer_any_heading(rao, w[sel], heading_deg + float(direction))
        for dof in h:
            h[dof][sel] = at[dof]
    h["net_heave"] = crane.net_heave_transfer(h["heave"], h["roll"], h["pitch"])

    # Synthesised on the frequency grid of the record's period: eq. 3's jitter makes a record
    # that does not wrap, and a SampledSignal is periodic over its K + 1 samples, so the jump at
    # the wrap came out as a glitch at t = 0 (7 m/s, 170 m/s^2 in the derivatives at moderate)
    # that an MRU compensator rings on for minutes. The long-crested path is periodic over the
    # same K + 1 samples (the RAO applied by FFT). The transfers stay those of the jittered
    # frequencies.
    n_samples = grid_size(2 * np.pi / components.d_omega_rad_s, dt_s) + 1
    d_omega = 2 * np.pi / (n_samples * dt_s)
    grid = np.rint(w / d_omega) * d_omega

    def record(transfer: np.ndarray | None) -> SampledSignal:
        c = components.amplitude_m * (1.0 if transfer is None else transfer)
        comp = WaveComponents(grid, np.abs(c), components.phase_rad + np.angle(c), components.d_omega_rad_s)
        return SampledSignal(synthesize_elevation(comp, dt_s), dt_s)

    return VesselMotion(wave=record(None), **{dof: record(h[dof]) for dof in h})


def expected_short_crested_rms(
    rao: RaoTable, sea: SeaState, heading_deg: float, spreading_s: float,
    crane: CraneGeometry | None = None, n_points: int = 4001,
) -> float:
    """Spectral rms of net heave in a cos-2s sea: ``sqrt(sum_j p_j integral |H(w, beta + theta_j)|^2 S dw)``, m.

    ``p_j`` are the probabilities of the direction bins the components are drawn on
    (:func:`~ahc_env.sea.spreading.direction_bins`).
    """
    centres, p = direction_bins(require_spreading(spreading_s))
    keep = p > 1e-12 * p.max()
    crane = crane or CraneGeometry()
    w = np.linspace(rao.omega_rad_s[0], rao.omega_rad_s[-1], n_points)
    density = sea.spectrum(w)
    var = 0.0
    for c, pj in zip(centres[keep], p[keep]):
        h = transfer_any_heading(rao, w, heading_deg + float(c))
        transfer = crane.net_heave_transfer(h["heave"], h["roll"], h["pitch"])
        var += pj * float(np.trapezoid(np.abs(transfer) ** 2 * density, w))
    return math.sqrt(var)


def transfer_any_heading(rao: RaoTable, omega_rad_s: np.ndarray, heading_deg: float) -> dict[str, np.ndarray]:
    """:meth:`RaoTable.transfer` at any heading on the circle.

    A spread sea reaches every heading, including those between a table's last mirrored heading
    and 360 deg that ``RaoTable.at_heading`` may not bracket; there the port-starboard mirror
    ``360 - b`` (roll negated) is used, the symmetry the table itself relies on.
    """
    b = float(heading_deg) % 360.0
    try:
        return rao.transfer(omega_rad_s, b)
    except ValueError:
        out = rao.transfer(omega_rad_s, (360.0 - b) % 360.0)
        out["roll"] = -out["roll"]
        return out
