"""A motion reference unit (MRU): heave from double-integrated accelerometers through a heave filter.

An MRU does not measure position. It measures the vertical acceleration at its mounting point
(here the crane tip, the point of eq. 6), integrates it twice and removes the integration drift
with a high-pass *heave filter* ``H(s)``. Heave, heave rate and acceleration therefore come out
as ``H(s)/s^2``, ``H(s)/s`` and ``H(s)`` applied to the measured acceleration ``a + b + w``
(true acceleration, bias, white noise). The filter leads and attenuates long-period motion, the
double integration turns accelerometer noise into low-frequency heave error, and the output is
sampled at the unit's rate and delivered after its latency.

This module computes exactly that, in closed form: the record of the true motion is a
trigonometric polynomial (:class:`~ahc_env.sea.record.SampledSignal`), so the filter's periodic
steady state is the record's spectrum times ``H(i w)/(i w)^2`` (the unit has been running long
before the episode starts, so it carries no start-up transient). The noise is generated on the
unit's own sample grid over the same period and filtered the same way; the test suite checks
both against ``scipy.signal`` (design and time-domain simulation) and the noise statistics
against their analytic propagation through the filter.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from scipy.integrate import quad

from ahc_env.validation import require_finite, require_positive
from ahc_env.sea.record import SampledSignal

#: Standard gravity, m/s^2 (to state accelerometer figures in micro-g).
G0_M_S2 = 9.80665
#: Heave-filter orders offered: 2 keeps a constant accelerometer bias as a heave offset
#: ``b / w_c^2``; 3 and 4 remove it (a triple zero at s = 0).
FILTER_ORDERS = (2, 3, 4)


@dataclass(frozen=True)
class MRUParams:
    """Parameters of the motion reference unit at the crane tip.

    Parameters
    ----------
    accel_noise_density : float
        White noise of the vertical accelerometer, (m/s^2)/sqrt(Hz), one-sided, flat up to the
        unit's Nyquist frequency ``output_rate_hz / 2``. Realistic: 25 ug/sqrt(Hz)
        (2.45e-4), the class of navigation-grade MEMS accelerometers in current MRUs (e.g. the
        Analog Devices ADXL355 datasheet: 22.5-25 ug/sqrt(Hz); quartz units are 2-5x lower).
    accel_bias_m_s2 : float
        Residual constant accelerometer bias after calibration, m/s^2. Realistic: 1e-3
        (about 0.1 mg, a typical in-run bias figure of MRU-class accelerometers). It reaches
        the heave only through an order-2 filter (as ``b / w_c^2``).
    filter_order : int
        Order of the Butterworth high-pass heave filter, 2, 3 or 4; 0 means no filter (only for
        the ideal unit). Realistic: 3, the lowest order that rejects a constant bias.
    filter_period_s : float
        Corner period ``2 pi / w_c`` of the heave filter, s. Realistic: 200 s. MRU vendors
        state the real-time heave filter by a period setting of about 16-30 s, the longest
        wave period followed within spec; a Butterworth high-pass leads a wave of period ``T``
        by about ``2 T / T_c`` rad, so following the net heave of the paper's seas (whose
        roll-driven part reaches 20 s and more) within "5 cm or 5 %" puts the corner an order
        of magnitude longer. 200 s keeps the preset within that spec in the paper's three
        seas (README table) while the double-integrated noise stays near 1.3 cm rms.
    output_rate_hz : float or None
        Rate of the unit's output, Hz; each output is held until the next (sample and hold).
        ``None``: continuous (ideal unit only). Realistic: 100 Hz (vendors offer 10-200 Hz;
        Kongsberg Seatex MRU 5+: up to 200 Hz).
    latency_s : float
        Delay from the instant a sample describes to the instant it is available, s.
        Realistic: 5 ms (vendors quote a few ms of output latency).

    The default instance is the ideal unit: the exact net heave and its derivatives.
    """

    accel_noise_density: float = 0.0
    accel_bias_m_s2: float = 0.0
    filter_order: int = 0
    filter_period_s: float = math.inf
    output_rate_hz: float | None = None
    latency_s: float = 0.0

    def __post_init__(self) -> None:
        density = require_finite("accel_noise_density", self.accel_noise_density)
        if density < 0:
            raise ValueError(f"accel_noise_density must be >= 0 (m/s^2)/sqrt(Hz), got {self.accel_noise_density!r}")
        require_finite("accel_bias_m_s2", self.accel_bias_m_s2)
        if self.filter_order not in (0, *FILTER_ORDERS) or isinstance(self.filter_order, bool):
            raise ValueError(f"filter_order must be one of {[0, *FILTER_ORDERS]}, got {self.filter_order!r}")
        object.__setattr__(self, "filter_order", int(self.filter_order))  # 3.0 from a config file is 3
        if self.filter_order:
            require_positive("filter_period_s", self.filter_period_s, "s")
        elif self.filter_period_s != math.inf:
            raise ValueError("filter_period_s needs a filter: set filter_order to 2, 3 or 4")
        if self.output_rate_hz is not None:
            require_positive("output_rate_hz", self.output_rate_hz, "Hz")
        latency = require_finite("latency_s", self.latency_s)
        if latency < 0:
            raise ValueError(f"latency_s must be >= 0 s, got {self.latency_s!r}")
        if not self.filter_order and (density > 0 or self.accel_bias_m_s2 != 0):
            raise ValueError(
                "filter_order must be 2, 3 or 4 when accel_noise_density or accel_bias_m_s2 is "
                "set: integrating a noisy accelerometer twice without a heave filter drifts"
            )
        if self.output_rate_hz is None and density > 0:
            raise ValueError("output_rate_hz must be set when accel_noise_density > 0 (the noise band ends at its Nyquist)")

    @property
    def is_ideal(self) -> bool:
        """True for the exact sensor (no filter, noise, bias, sampling or latency)."""
        return (self.filter_order == 0 and self.output_rate_hz is None and self.latency_s == 0.0)

    @property
    def corner_rad_s(self) -> float:
        """Heave-filter corner frequency ``w_c``, rad/s (0 without a filter)."""
        return 2 * math.pi / self.filter_period_s if self.filter_order else 0.0


#: The presets of the env's ``mru`` option.
MRU_PRESETS: dict[str, MRUParams] = {
    "ideal": MRUParams(),
    "realistic": MRUParams(
        accel_noise_density=25e-6 * G0_M_S2,
        accel_bias_m_s2=1e-3,
        filter_order=3,
        filter_period_s=200.0,
        output_rate_hz=100.0,
        latency_s=5e-3,
    ),
}


def mru_params_from(spec: str | Mapping[str, float] | MRUParams | None) -> MRUParams:
    """Resolve the env's ``mru`` option.

    ``"ideal"`` / ``None`` (exact sensor), ``"realistic"``, an :class:`MRUParams`, or a mapping
    of :class:`MRUParams` fields that override the realistic preset (e.g.
    ``{"filter_period_s": 60}``). ValueError names an unknown key or a bad value.
    """
    if spec is None:
        return MRU_PRESETS["ideal"]
    if isinstance(spec, MRUParams):
        return spec
    if isinstance(spec, str):
        if spec not in MRU_PRESETS:
            raise ValueError(f"mru must be one of {sorted(MRU_PRESETS)}, a mapping of MRUParams fields or an MRUParams; got {spec!r}")
        return MRU_PRESETS[spec]
    if isinstance(spec, Mapping):
        names = [f.name for f in dataclasses.fields(MRUParams)]
        unknown = sorted(set(spec) - set(names))
        if unknown:
            raise ValueError(f"mru got unknown keys {unknown}; allowed: {names}")
        try:
            return dataclasses.replace(MRU_PRESETS["realistic"], **dict(spec))
        except ValueError as exc:
            raise ValueError(f"mru: {exc}") from None
    raise ValueError(f"mru must be one of {sorted(MRU_PRESETS)}, a mapping of MRUParams fields or an MRUParams; got {spec!r}")


def butterworth_highpass(order: int, corner_rad_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Analog Butterworth high-pass ``H(s) = s^n / prod_k (s - p_k)``, coefficients highest power first.

    The poles ``p_k = w_c exp(i pi (2k + n - 1) / (2n))``, ``k = 1..n``, lie on the left half of
    the circle of radius ``w_c``; ``|H(i w)|^2 = 1 / (1 + (w_c / w)^(2n))``.

    Returns
    -------
    b, a : ndarray
        Numerator and denominator of ``H(s)`` (``scipy.signal.freqs`` convention).
    """
    if order not in FILTER_ORDERS:
        raise ValueError(f"filter_order must be one of {list(FILTER_ORDERS)}, got {order!r}")
    wc = require_positive("corner_rad_s", corner_rad_s, "rad/s")
    k = np.arange(1, order + 1)
    poles = wc * np.exp(1j * np.pi * (2 * k + order - 1) / (2 * order))
    a = np.real(np.poly(poles))
    b = np.zeros(order + 1)
    b[0] = 1.0
    return b, a


def heave_transfer(params: MRUParams, omega_rad_s: np.ndarray, output: int) -> np.ndarray:
    """Transfer from measured acceleration to output ``output`` at ``s = i w``.

    ``output`` 0: heave, ``H(s)/s^2`` (m per m/s^2); 1: heave rate, ``H(s)/s``; 2: acceleration,
    ``H(s)``. At ``w = 0`` the limits are taken (an order-2 filter passes a constant to the heave
    as ``1 / w_c^2``). The ideal unit (no filter) gives the plain integrators ``1/(i w)^p`` with 0 at
    ``w = 0``.
    """
    if output not in (0, 1, 2):
        raise ValueError(f"output must be 0 (heave), 1 (rate) or 2 (acceleration), got {output!r}")
    w = np.asarray(omega_rad_s, dtype=float)
    s = 1j * w
    power = 2 - output  # integrations after the filter
    out = np.zeros(w.shape, dtype=complex)
    nz = w != 0
    if params.filter_order == 0:
        out[nz] = s[nz] ** (-power)
        return out
    b, a = butterworth_highpass(params.filter_order, params.corner_rad_s)
    # H(s)/s^p = s^(n-p) / A(s): evaluated without dividing by s, so w = 0 is exact too.
    out[:] = s ** (params.filter_order - power) / np.polyval(a, s)
    return out


@dataclass(frozen=True)
class MRUOutput:
    """The unit's output samples and when each becomes available.

    Attributes
    ----------
    sample_t_s : ndarray, shape (m,)
        Instants the samples describe, ``j / output_rate_hz``, s.
    values : ndarray, shape (m, 3)
        Heave (m), heave rate (m/s) and acceleration (m/s^2) of each sample.
    latency_s : float
        Each sample is available ``latency_s`` after the instant it describes.
    params : MRUParams or None
        The unit that produced them (its filter settings are what a policy may compensate,
        :mod:`ahc_env.sensors.compensation`).
    """

    sample_t_s: np.ndarray
    values: np.ndarray
    latency_s: float
    params: MRUParams | None = None

    def at(self, t_s: np.ndarray) -> np.ndarray:
        """What the unit shows at times ``t_s`` (the latest available sample, held), shape ``(len(t), 3)``.

        Before the first sample is available the first sample is shown (the unit was running).
        """
        t = np.asarray(t_s, dtype=float)
        dt = self.sample_t_s[1] - self.sample_t_s[0]
        j = np.floor((t - self.latency_s - self.sample_t_s[0]) / dt + 1e-9).astype(np.int64)
        if j.size and j.max() >= self.sample_t_s.size:
            raise ValueError(f"t_s reaches {t.max()} s, past the MRU's last sample")
        return self.values[np.clip(j, 0, None)]


def mru_measure(
    net_heave: SampledSignal,
    params: MRUParams,
    duration_s: float,
    rng: np.random.Generator,
) -> MRUOutput:
    """The MRU's heave, heave rate and acceleration over ``[0, duration_s]``.

    Parameters
    ----------
    net_heave : SampledSignal
        The true vertical motion of the crane tip (eq. 6), m, treated as periodic over its record.
        Its exact second spectral derivative is the true acceleration the accelerometer senses.
    params : MRUParams
        The unit; an ideal unit returns the exact signal sampled at the record's spacing.
    duration_s : float
        Span the output must cover, s (at most the record's length).
    rng : numpy.random.Generator
        Source of the accelerometer noise (one draw of the whole noise record).

    Returns
    -------
    MRUOutput
        Samples at ``j / output_rate_hz`` (the record's spacing for a continuous unit).

    Notes
    -----
    The periodic steady state is causal on the record's periodic extension: just after
    ``t = 0`` the filter's memory (time constant ``2 / w_c`` for order 3, 64 s at the preset's
    200 s corner) holds the record's *end*. The env's records are longer than their episodes
    (1000 s for 200 s by default, 10000 s for 1060 s in evaluation), so that end lies beyond
    the episode; a record only just longer than its episode would let the first minutes' heave
    error carry a faint trace of the episode's last minutes.
    """
    span = require_positive("duration_s", duration_s, "s")
    period = net_heave.dt_s * net_heave.samples.size  # the period SampledSignal assumes
    if span > net_heave.end_s + 1e-9:
        raise ValueError(f"duration_s ({span}) exceeds the net-heave record ({net_heave.end_s} s)")
    rate = params.output_rate_hz or 1.0 / net_heave.dt_s
    dt = 1.0 / rate
    n_out = int(math.floor(span * rate + 1e-9)) + 1
    t = np.arange(n_out) * dt

    # Truth through the filter: the record's acceleration spectrum times H(s)/s^2 gives a
    # filtered trigonometric polynomial, whose exact derivatives are the rate and acceleration.
    accel = net_heave.derivative_samples(2)
    omega = 2 * np.pi * np.fft.rfftfreq(accel.size, net_heave.dt_s)
    heave = np.fft.irfft(np.fft.rfft(accel) * heave_transfer(params, omega, 0), accel.size)
    if params.filter_order == 0:
        heave = heave + net_heave.samples.mean()  # the ideal unit knows the mean position too
    filtered = SampledSignal(heave, net_heave.dt_s, net_heave.t0_s)
    values = np.stack([filtered.evaluate(t, order) for order in range(3)], axis=1)

    if params.accel_noise_density > 0 or params.accel_bias_m_s2 != 0:
        values += accelerometer_error(params, period, rng)[:n_out]
    values.setflags(write=False)
    return MRUOutput(t, values, params.latency_s, params)


def accelerometer_error(params: MRUParams, period_s: float, rng: np.random.Generator) -> np.ndarray:
    """Heave, rate and acceleration error from accelerometer noise and bias, shape ``(m, 3)``.

    White noise of one-sided density ``accel_noise_density^2`` on ``[0, rate/2]`` (variance
    ``density^2 rate / 2``) plus the bias, sampled at the output rate over ``period_s`` and
    filtered in the periodic steady state (its DC bin carries the bias).
    """
    rate = require_positive("output_rate_hz", params.output_rate_hz or 0.0, "Hz")
    n = int(math.ceil(period_s * rate - 1e-9))
    w = params.accel_noise_density * math.sqrt(rate / 2) * rng.standard_normal(n) + params.accel_bias_m_s2
    spectrum = np.fft.rfft(w)
    omega = 2 * np.pi * np.fft.rfftfreq(n, 1.0 / rate)
    return np.stack([np.fft.irfft(spectrum * heave_transfer(params, omega, p), n) for p in range(3)], axis=1)


def noise_heave_variance(params: MRUParams, output: int = 0) -> float:
    """Analytic variance of the noise in output ``output`` (0 heave, 1 rate, 2 acceleration).

    ``integral_0^{rate/2} density^2 |G(i 2 pi f)|^2 df`` for the transfer ``G`` of
    :func:`heave_transfer`; the bias adds ``(b G(0))^2`` (nonzero for an order-2 heave only).
    """
    if params.output_rate_hz is None:
        return 0.0
    nyquist = params.output_rate_hz / 2
    wc_hz = params.corner_rad_s / (2 * np.pi)

    def density(f: float) -> float:
        return float(np.abs(heave_transfer(params, np.array([2 * np.pi * f]), output)[0]) ** 2)

    points = [p for p in (wc_hz / 4, wc_hz, 4 * wc_hz) if 0 < p < nyquist]
    var = params.accel_noise_density**2 * quad(density, 0.0, nyquist, points=points, limit=400)[0]
    dc = heave_transfer(params, np.array([0.0]), output)[0].real
    return var + (params.accel_bias_m_s2 * dc) ** 2
