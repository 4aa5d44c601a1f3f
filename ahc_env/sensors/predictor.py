"""Causal vessel-motion predictor: an autoregressive model of the net heave, identified on line.

The model
---------
The MRU's net heave ``z_k = z_winch(k Ts)`` sampled every ``Ts`` (20 Hz by default) is modelled
as an AR(p) process::

    z_k = a_1 z_{k-1} + a_2 z_{k-2} + ... + a_p z_{k-p} + e_k

Its coefficients are identified *causally*, from the samples a controller has already seen:
:meth:`ARPredictor.fit` solves the least-squares problem over a history (a controller calls it
once its warm-up record is long enough, e.g. after 30 s of the 60 s unscored start-up; QR, not
normal equations, because at 20 Hz a wave record's lagged samples are nearly collinear), and
:meth:`ARPredictor.update` then takes each new sample: it shifts the lag buffer and, every
``refit_every`` samples, re-identifies the coefficients on the latest ``window`` samples.
:meth:`ARPredictor.forecast` iterates the model over the horizon from the latest ``p`` samples
(the certainty-equivalent ``h``-step forecast: unknown future innovations set to zero).

Least squares does not keep the model stable. On the smooth records of a long swell it can put a
pole well outside the unit circle (modulus 1.45-2.25 in 15-17 s swells, README "A defect found
here"); the forecast then holds to a few seconds ahead and explodes beyond (10^5 m at 6 s), and a
controller planning on it fails. So every fit reflects the poles outside the unit circle to
``1 / conj(pole)`` (:func:`stabilise_ar_nb`; MATLAB's ``polystab``): a wave record is a
stationary process, whose AR model is stable, and the reflected polynomial keeps the fitted
spectrum's shape (``|A(e^{jw})|`` up to a constant factor). A stable fit is left as it is, bit for bit.

Nothing here knows the sea state: the model is the same for every scenario and learns only
from the samples it is given.

It lives in the env's layer (not in :mod:`baselines`) because the env itself uses it: the
observation's ``preview="predicted"`` is :func:`predicted_preview` of the MRU samples.

The state lives in flat float64 arrays so the compiled closed loops of the controllers
(:mod:`baselines.lqg`, :mod:`baselines.mpc_predict`) run the very same kernels
(:func:`ar_fit_nb`, :func:`ar_update_nb`, :func:`ar_refit_nb`, :func:`ar_forecast_nb`) as this class.
"""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["ARPredictor", "ar_fit_nb", "ar_refit_nb", "ar_update_nb", "ar_forecast_nb", "forecast_errors",
           "householder_lstsq_nb", "predicted_preview", "stabilise_ar_nb"]

#: Default model order and sample time: AR(12) at 20 Hz (0.6 s of lags).
DEFAULT_ORDER = 12
DEFAULT_DT_S = 0.05


@numba.njit(cache=True)
def householder_lstsq_nb(X, y):
    """Least-squares solution of ``X b = y`` by Householder QR (``X`` and ``y`` are overwritten).

    Single-threaded loops: a refit inside a closed loop must not wait on a threaded LAPACK.
    """
    n, p = X.shape
    for j in range(p):
        sigma = 0.0
        for i in range(j, n):
            sigma += X[i, j] * X[i, j]
        norm = math.sqrt(sigma)
        if norm == 0.0:
            continue
        alpha = -norm if X[j, j] >= 0.0 else norm
        vnorm2 = sigma - 2.0 * alpha * X[j, j] + alpha * alpha
        X[j, j] -= alpha
        for c in range(j + 1, p):
            t = 0.0
            for i in range(j, n):
                t += X[i, j] * X[i, c]
            t *= 2.0 / vnorm2
            for i in range(j, n):
                X[i, c] -= t * X[i, j]
        t = 0.0
        for i in range(j, n):
            t += X[i, j] * y[i]
        t *= 2.0 / vnorm2
        for i in range(j, n):
            y[i] -= t * X[i, j]
        X[j, j] = alpha
    b = np.zeros(p)
    for j in range(p - 1, -1, -1):
        if X[j, j] == 0.0:
            continue
        t = y[j]
        for c in range(j + 1, p):
            t -= X[j, c] * b[c]
        b[j] = t / X[j, j]
    return b


@numba.njit(cache=True)
def stabilise_ar_nb(coef):
    """Reflect every pole of the AR model ``coef`` (``a_1 .. a_p``) outside the unit circle to
    ``1 / conj(pole)``, in place; a model without one is left untouched.

    The poles are the eigenvalues of the model's companion matrix (complex arithmetic, as numba's
    ``eigvals`` keeps the input's domain); the coefficients are rebuilt from the reflected poles as
    ``1 - a_1 q^-1 - ... - a_p q^-p = prod_i (1 - r_i q^-1)``, whose imaginary parts cancel in
    conjugate pairs.
    """
    p = coef.shape[0]
    C = np.zeros((p, p), dtype=np.complex128)
    for j in range(p):
        C[0, j] = coef[j]
    for i in range(1, p):
        C[i, i - 1] = 1.0
    roots = np.linalg.eigvals(C)
    changed = False
    for i in range(p):
        r = abs(roots[i])
        if r > 1.0:
            roots[i] = roots[i] / (r * r)
            changed = True
    if not changed:
        return
    poly = np.zeros(p + 1, dtype=np.complex128)
    poly[0] = 1.0
    for i in range(p):
        for k in range(i + 1, 0, -1):
            poly[k] = poly[k] - roots[i] * poly[k - 1]
    for j in range(p):
        coef[j] = -poly[j + 1].real


@numba.njit(cache=True)
def ar_fit_nb(history, order, coef):
    """Least-squares AR(``order``) fit of ``history`` (oldest first) into ``coef`` (order,).

    Solved by Householder QR (:func:`householder_lstsq_nb`), not normal equations: at 20 Hz the
    lagged samples of a wave record are nearly collinear; then made stable
    (:func:`stabilise_ar_nb`). Returns the rms one-step residual of the stable model.
    """
    n = history.shape[0] - order
    X = np.empty((n, order))
    y = np.empty(n)
    for i in range(n):
        t = i + order
        y[i] = history[t]
        for j in range(order):
            X[i, j] = history[t - 1 - j]
    sol = householder_lstsq_nb(X.copy(), y.copy())
    stabilise_ar_nb(sol)
    res = 0.0
    for i in range(n):
        e = y[i]
        for j in range(order):
            e -= sol[j] * X[i, j]
        res += e * e
    for j in range(order):
        coef[j] = sol[j]
    return math.sqrt(res / max(n, 1))


@numba.njit(cache=True)
def ar_update_nb(coef, lags, ring, count, sample):
    """Take one new sample: shift it into ``lags`` (latest first) and into the ring buffer.

    ``ring`` holds the last ``ring.size`` samples, sample ``i`` (0-based count) at
    ``ring[i % ring.size]``; ``count`` is the number of samples stored before this one.
    Returns the one-step prediction error of the current coefficients.
    """
    p = coef.shape[0]
    pred = 0.0
    for j in range(p):
        pred += coef[j] * lags[j]
    for j in range(p - 1, 0, -1):
        lags[j] = lags[j - 1]
    lags[0] = sample
    ring[count % ring.shape[0]] = sample
    return sample - pred


@numba.njit(cache=True)
def ar_refit_nb(coef, ring, count, order, scratch):
    """Least-squares refit of ``coef`` on the ring buffer's samples (oldest first).

    ``count`` samples have been stored in total; ``scratch`` holds at least ``ring.size``
    float64. Returns the rms one-step residual.
    """
    m = ring.shape[0]
    n = min(count, m)
    start = count - n
    for i in range(n):
        scratch[i] = ring[(start + i) % m]
    return ar_fit_nb(scratch[:n], order, coef)


@numba.njit(cache=True)
def ar_forecast_nb(coef, lags, out, work):
    """``out[h] = z_hat(k + h + 1)``, the ``h + 1``-step forecast from ``lags`` (latest first).

    ``work`` is scratch of at least ``order`` float64.
    """
    p = coef.shape[0]
    buf = work[:p]
    for j in range(p):
        buf[j] = lags[j]
    for h in range(out.shape[0]):
        s = 0.0
        for j in range(p):
            s += coef[j] * buf[j]
        for j in range(p - 1, 0, -1):
            buf[j] = buf[j - 1]
        buf[0] = s
        out[h] = s


def _check_finite(name: str, values: np.ndarray) -> None:
    if not np.all(np.isfinite(values)):
        raise ValueError(f"{name} contains NaN or inf; the predictor needs finite MRU samples")


class ARPredictor:
    """AR(p) forecaster of the net heave, fitted on a causal history and updated per sample.

    Parameters
    ----------
    order : int
        Model order ``p`` (default 12).
    dt_s : float
        Sample time of the samples it is given, s (default 0.05: 20 Hz).
    refit_every : int
        Re-identify the coefficients every this many :meth:`update` samples, by least squares
        on the last ``window`` samples (0: keep the coefficients of :meth:`fit`).
    window : int
        Samples kept for the refits (default 2400: the last 120 s at 20 Hz).

    Recursive least squares would refine the coefficients at every sample, but at 20 Hz its
    covariance (the inverse of a Gram matrix with condition number near 1e16) loses all
    precision and the model goes unstable within seconds (measured: 4 s forecast errors of
    1e3-1e4 % of the signal); a periodic QR refit on a sliding window is the robust recursion.

    Examples
    --------
    >>> pred = ARPredictor()
    >>> pred.fit(z_history)           # samples seen so far, oldest first, every dt_s
    >>> pred.update(z_now)            # each new sample
    >>> z_future = pred.forecast(80)  # z at t + dt_s, ..., t + 80 dt_s
    """

    def __init__(self, order: int = DEFAULT_ORDER, dt_s: float = DEFAULT_DT_S, refit_every: int = 1200,
                 window: int = 2400) -> None:
        if not isinstance(order, (int, np.integer)) or order < 1:
            raise ValueError(f"order must be a positive integer, got {order!r}")
        if not (math.isfinite(dt_s) and dt_s > 0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
        if not isinstance(refit_every, (int, np.integer)) or refit_every < 0:
            raise ValueError(f"refit_every must be a non-negative integer, got {refit_every!r}")
        if not isinstance(window, (int, np.integer)) or window < 4 * order:
            raise ValueError(f"window must be an integer >= 4 * order = {4 * order}, got {window!r}")
        self.order = int(order)
        self.dt_s = float(dt_s)
        self.refit_every = int(refit_every)
        self.window = int(window)
        self.coef = np.zeros(self.order)
        self.lags = np.zeros(self.order)
        self.residual_rms = math.nan
        self._ring = np.zeros(self.window)
        self._scratch = np.zeros(self.window)
        self._work = np.zeros(self.order)
        self._count = 0
        self._since_fit = 0

    @property
    def min_history(self) -> int:
        """Samples :meth:`fit` needs: ``4 p`` (at least three equations per coefficient)."""
        return 4 * self.order

    @property
    def fitted(self) -> bool:
        return self._count > 0

    def fit(self, history: np.ndarray) -> "ARPredictor":
        """Identify the coefficients by least squares on ``history`` (samples every ``dt_s``,
        oldest first) and load its last ``p`` samples as the lag buffer."""
        h = np.ascontiguousarray(history, dtype=np.float64).reshape(-1)
        if h.size < self.min_history:
            raise ValueError(f"history has {h.size} samples; an AR({self.order}) fit needs at least "
                             f"{self.min_history}")
        _check_finite("history", h)
        self.residual_rms = float(ar_fit_nb(h, self.order, self.coef))
        self.lags[:] = h[::-1][:self.order]
        kept = h[-self.window:]
        self._ring[:kept.size] = kept
        self._count = kept.size
        self._since_fit = 0
        return self

    def update(self, sample: float) -> float:
        """Take the next sample (``dt_s`` after the last); return its one-step prediction error
        (of the coefficients before any refit this sample triggers)."""
        self._require_fit("update")
        s = float(sample)
        if not math.isfinite(s):
            raise ValueError(f"sample must be finite, got {sample!r}")
        err = float(ar_update_nb(self.coef, self.lags, self._ring, self._count, s))
        self._count += 1
        self._since_fit += 1
        if self.refit_every and self._since_fit >= self.refit_every:
            self.residual_rms = float(ar_refit_nb(self.coef, self._ring, self._count, self.order, self._scratch))
            self._since_fit = 0
        return err

    def forecast(self, horizon: int) -> np.ndarray:
        """``z`` forecast at ``t + dt_s, ..., t + horizon dt_s`` (shape (horizon,)), ``t`` the
        latest sample's time."""
        self._require_fit("forecast")
        if not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be a positive integer number of samples, got {horizon!r}")
        out = np.empty(int(horizon))
        ar_forecast_nb(self.coef, self.lags, out, self._work)
        return out

    def poles(self) -> np.ndarray:
        """Roots of ``1 - a_1 q^-1 - ... - a_p q^-p`` (discrete-time poles of the model)."""
        return np.roots(np.concatenate([[1.0], -self.coef]))

    def _require_fit(self, what: str) -> None:
        if not self.fitted:
            raise ValueError(f"cannot {what} before fit(): the predictor needs at least "
                             f"{self.min_history} samples of history (AR({self.order}))")


def forecast_errors(z: np.ndarray, dt_s: float, fit_samples: int, horizons_s: tuple[float, ...],
                    predictor: ARPredictor | None = None) -> dict[float, float]:
    """Rms forecast error as a fraction of the signal's rms, per horizon, run causally over ``z``.

    ``z`` is sampled every ``dt_s``; the predictor is fitted on the first ``fit_samples``, then
    updated with every later sample and asked for its forecast after each; errors are collected
    wherever the forecast target lies inside the record.
    """
    pred = predictor or ARPredictor(dt_s=dt_s)
    z = np.asarray(z, dtype=float)
    steps = [int(round(h / dt_s)) for h in horizons_s]
    hmax = max(steps)
    pred.fit(z[:fit_samples])
    sq = np.zeros(len(steps))
    cnt = np.zeros(len(steps))
    for k in range(fit_samples, z.size):
        pred.update(z[k])
        if k + hmax < z.size:
            f = pred.forecast(hmax)
            for i, s in enumerate(steps):
                sq[i] += (f[s - 1] - z[k + s]) ** 2
                cnt[i] += 1
    sig = float(np.sqrt(np.mean(z[fit_samples:] ** 2)))
    return {h: float(np.sqrt(sq[i] / cnt[i]) / sig) for i, h in enumerate(horizons_s)}


@numba.njit(cache=True)
def _preview_rows(z, fit_samples, refit_every, order, window, lead_steps, out):
    # the forecast for every instant from the samples up to it; before the fit, the present
    # value (a zero-order hold, the only forecast without a model)
    n = z.shape[0]
    coef = np.zeros(order)
    lags = np.zeros(order)
    ring = np.zeros(window)
    scratch = np.zeros(window)
    work = np.zeros(order)
    horizon = int(math.ceil(lead_steps[-1] - 1e-9))
    fc = np.zeros(horizon + 1)
    for k in range(n):
        ar_update_nb(coef, lags, ring, k, z[k])
        count = k + 1
        if count == fit_samples or (count > fit_samples and refit_every > 0
                                    and (count - fit_samples) % refit_every == 0):
            ar_refit_nb(coef, ring, count, order, scratch)
        if count < fit_samples:
            for j in range(lead_steps.shape[0]):
                out[k, j] = z[k]
            continue
        fc[0] = z[k]
        ar_forecast_nb(coef, lags, fc[1:], work)
        for j in range(lead_steps.shape[0]):
            s = lead_steps[j]
            i = min(int(math.floor(s)), horizon - 1)
            f = s - i
            out[k, j] = fc[i] + f * (fc[i + 1] - fc[i])


def predicted_preview(z: np.ndarray, dt_s: float, lead_s: np.ndarray, fit_s: float = 30.0,
                      predictor: ARPredictor | None = None) -> np.ndarray:
    """The predictor's forecast of ``z`` at ``t_k + lead_s`` from the samples up to ``t_k``.

    Parameters
    ----------
    z : ndarray, shape (n,)
        MRU net-heave samples every ``dt_s`` (the env's control instants), m.
    dt_s : float
        Their spacing, s; the predictor runs at this rate.
    lead_s : ndarray, shape (m,)
        Increasing positive leads, s (the env's ``j preview_dt``); between forecast samples the
        forecast is interpolated linearly.
    fit_s : float
        History before the first fit, s (until then the slots hold the present value).
    predictor : ARPredictor, optional
        Order, refit period and window (default ``ARPredictor(dt_s=dt_s)``); it is not modified.

    Returns
    -------
    ndarray, shape (n, m)
        Row ``k``: the causal forecast at instant ``k``.
    """
    p = predictor or ARPredictor(dt_s=dt_s)
    z = np.ascontiguousarray(z, dtype=np.float64).reshape(-1)
    _check_finite("z", z)
    lead = np.ascontiguousarray(lead_s, dtype=np.float64).reshape(-1) / dt_s
    if lead.size == 0 or np.any(lead <= 0) or np.any(np.diff(lead) <= 0):
        raise ValueError("lead_s must be a non-empty increasing sequence of positive leads")
    fit_samples = max(int(round(fit_s / dt_s)), p.min_history)
    out = np.empty((z.size, lead.size))
    _preview_rows(z, fit_samples, p.refit_every, p.order, max(p.window, fit_samples), lead, out)
    return out
