"""Validated configuration of AHC-v0: one frozen dataclass that every env argument lands in."""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ahc_env.validation import checked_keywords, require_finite, require_in_range, require_int, require_positive
from ahc_env.plant import WinchParams
from ahc_env.sea.noise import PAPER_DISTURBANCE, PAPER_NOISE, FlatBand
from ahc_env.sea.spreading import require_spreading
from ahc_env.sea.spectra import SEA_STATES, SeaState, sea_state_from
from ahc_env.sensors.compensation import require_band_edge, require_gain_window
from ahc_env.sensors.estimator import require_history
from ahc_env.sensors.mru import MRU_PRESETS, MRUParams, mru_params_from
from ahc_env.vessel.motion import CraneGeometry
from ahc_env.vessel.rao import RaoTable, read_rao_csv

#: Keys a domain-randomisation mapping may hold as a ``(low, high)`` range drawn uniformly.
RANDOMIZE_KEYS = ("hs_m", "tp_s", "heading_deg", "payload_mass_kg", "setpoint_m")
#: Keys it may hold as a list of choices, one drawn per episode with equal odds: the encoder
#: noise (as ``noise``), the motion sensor (as ``mru``) and the spreading (as ``spreading_s``).
RANDOMIZE_CHOICE_KEYS = ("noise", "mru", "spreading_s")
#: Plant step when a disturbance or sensor noise is on (they are held over it), s.
NOISY_SIM_DT = 0.01
#: Step of the wave record the env draws its signals from (the study's 0.1 s).
RECORD_DT_S = 0.1
#: Largest working set one env may need, bytes (estimated up front by :func:`estimated_bytes`):
#: sizes past it are refused with a ValueError before anything is allocated.
MEMORY_CAP_BYTES = 4 * 2**30
#: What the preview slots hold: the true future net heave, or the causal predictor's forecast of
#: it from the MRU samples seen so far (ahc_env.sensors.predictor), which keeps an agent causal.
PREVIEW_SOURCES = ("true", "predicted")


def _band(name: str, value: Any, presets: Mapping[str, FlatBand], default_band: FlatBand) -> FlatBand | None:
    if value is None or isinstance(value, FlatBand):
        return value
    if isinstance(value, str):
        if value not in presets:
            raise ValueError(f"{name} must be None, one of {sorted(presets)}, a density or a FlatBand; got {value!r}")
        return presets[value]
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        density = require_positive(name, value)
        return FlatBand(density, default_band.omega_low_rad_s, default_band.omega_high_rad_s)
    raise ValueError(f"{name} must be None, one of {sorted(presets)}, a density or a FlatBand; got {value!r}")


@dataclass(frozen=True)
class AHCConfig:
    """Every argument of ``gym.make("AHC-v0", ...)``; see :class:`ahc_env.envs.AHCEnv` for meanings."""

    sea_state: SeaState = SEA_STATES["moderate"]
    heading_deg: float = 135.0
    episode_s: float = 200.0
    control_dt: float = 0.05
    sim_dt: float = 0.05
    disturbance: FlatBand | None = None
    noise: FlatBand | None = None
    winch: WinchParams = field(default_factory=WinchParams)
    crane: CraneGeometry = field(default_factory=CraneGeometry)
    rao: RaoTable | None = None
    command_scale: float = 5.0
    preview_steps: int = 0
    preview_dt: float = 0.5
    randomize: Mapping[str, tuple[float, float]] | None = None
    rope_travel_m: float = 10.0
    command_penalty: float = 1e-3
    record_s: float = 1000.0
    setpoint_step: tuple[float, float, float] | None = None
    mru: MRUParams = MRU_PRESETS["ideal"]
    spreading_s: float | None = None
    preview: str = "true"
    obs_history: int = 1
    mru_band_rad_s: float = 0.0
    mru_gain_window_s: float = 0.0
    mru_history_s: float = 0.0
    #: Per-episode choices of ``randomize``'s list keys, parsed: name -> tuple of values.
    choices: Mapping[str, tuple[Any, ...]] | None = None

    @classmethod
    @checked_keywords("AHC-v0")
    def from_kwargs(
        cls,
        sea_state: str | Mapping[str, float] | SeaState = "moderate",
        heading_deg: float = 135.0,
        episode_s: float = 200.0,
        control_dt: float = 0.05,
        sim_dt: float | None = None,
        disturbance: None | str | float | FlatBand = None,
        noise: None | str | float | FlatBand = None,
        payload_mass: float | None = None,
        winch: Mapping[str, float] | WinchParams | None = None,
        crane: Mapping[str, float] | CraneGeometry | None = None,
        rao: RaoTable | str | os.PathLike[str] | None = None,
        command_scale: float = 5.0,
        preview_steps: int = 0,
        preview_dt: float = 0.5,
        randomize: Mapping[str, tuple[float, float]] | None = None,
        rope_travel_m: float = 10.0,
        command_penalty: float = 1e-3,
        record_s: float = 1000.0,
        setpoint_step: tuple[float, float, float] | None = None,
        mru: str | Mapping[str, float] | MRUParams | None = "ideal",
        spreading_s: float | None = None,
        preview: str = "true",
        obs_history: int = 1,
        mru_band_rad_s: float = 0.0,
        mru_gain_window_s: float = 0.0,
        mru_history_s: float = 0.0,
    ) -> "AHCConfig":
        """Parse and validate the env's keyword arguments (ValueError names the argument)."""
        sea = sea_state_from(sea_state)
        heading = require_finite("heading_deg", heading_deg) % 360.0  # periodic: any finite heading
        heading = 0.0 if heading >= 360.0 else heading  # -1e-20 % 360 is 360.0
        episode = require_positive("episode_s", episode_s, "s")
        control = require_positive("control_dt", control_dt, "s")
        disturbance_band = _band("disturbance", disturbance, {"paper": PAPER_DISTURBANCE}, PAPER_DISTURBANCE)
        noise_band = _band("noise", noise, PAPER_NOISE, PAPER_NOISE["low"])
        sensor = mru_params_from(mru)
        choices = None
        if randomize is not None:
            randomize, choices = _validate_randomize(randomize)
        noises = [noise_band, *(choices or {}).get("noise", ())]
        sensors = [sensor, *(choices or {}).get("mru", ())]
        if sim_dt is None:
            sim_dt = default_sim_dt(control, disturbance_band is not None or any(n is not None for n in noises)
                                    or not all(m.is_ideal for m in sensors))
        sim = require_positive("sim_dt", sim_dt, "s")
        for unit in sensors:
            if unit.output_rate_hz is not None and unit.output_rate_hz * sim > 1.0 + 1e-9:
                raise ValueError(
                    f"mru output_rate_hz ({unit.output_rate_hz}) must not exceed the plant's rate "
                    f"1/sim_dt = {1.0 / sim:.6g} Hz; lower it or pass a smaller sim_dt"
                )
        ratio = control / sim
        if sim > control or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(f"control_dt ({control}) must be a whole multiple of sim_dt ({sim})")
        if episode < control:
            raise ValueError(f"episode_s ({episode}) must be at least one control_dt ({control})")

        if isinstance(winch, WinchParams):
            params = winch
        else:
            _require_mapping("winch", winch, WinchParams)
            params = WinchParams().with_overrides(**dict(winch or {}))
        if payload_mass is not None:
            params = params.with_overrides(payload_mass_kg=require_positive("payload_mass", payload_mass, "kg"))
        if isinstance(crane, CraneGeometry):
            geometry = crane
        else:
            _require_mapping("crane", crane, CraneGeometry)
            geometry = CraneGeometry(**dict(crane or {}))

        preview_steps = require_int("preview_steps", preview_steps, 0)
        if preview not in PREVIEW_SOURCES:
            raise ValueError(f"preview must be one of {list(PREVIEW_SOURCES)}, got {preview!r}")
        if preview == "predicted" and preview_steps == 0:
            raise ValueError('preview="predicted" needs preview_steps >= 1 (the forecast fills the preview slots)')
        lead_s = require_positive("preview_dt", preview_dt, "s")
        history = require_int("obs_history", obs_history, 1)
        if setpoint_step is not None:
            try:
                t_on, t_off, height = (require_finite("setpoint_step", v) for v in setpoint_step)
            except (TypeError, ValueError):
                raise ValueError(f"setpoint_step must be (t_on_s, t_off_s, height_m), got {setpoint_step!r}") from None
            if not (0 <= t_on < t_off and all(map(math.isfinite, (t_on, t_off, height)))):
                raise ValueError(f"setpoint_step needs 0 <= t_on_s < t_off_s and a finite height, got {setpoint_step!r}")
            setpoint_step = (t_on, t_off, height)
        record = max(require_positive("record_s", record_s, "s"), episode + lead_s * preview_steps + 1.0)
        record = math.ceil(record / RECORD_DT_S - 1e-9) * RECORD_DT_S
        _check_memory(episode, control, sim, preview_steps, record)
        table = _rao(rao)
        _check_heading_coverage(table, heading, randomize)
        band = require_band_edge("mru_band_rad_s", mru_band_rad_s)
        window = require_gain_window("mru_gain_window_s", mru_gain_window_s)
        if window > 0 and not band > 0:
            raise ValueError("mru_gain_window_s > 0 corrects the compensated chain's gain: it needs "
                             f"mru_band_rad_s > 0 (the compensation), got mru_band_rad_s {mru_band_rad_s!r}")
        history_s = require_history("mru_history_s", mru_history_s, band)
        return cls(
            sea_state=sea, heading_deg=heading, episode_s=episode, control_dt=control, sim_dt=sim,
            disturbance=disturbance_band, noise=noise_band,
            winch=params, crane=geometry, rao=table,
            command_scale=require_positive("command_scale", command_scale),
            preview_steps=int(preview_steps), preview_dt=lead_s, randomize=randomize,
            rope_travel_m=require_positive("rope_travel_m", rope_travel_m, "m"),
            command_penalty=require_in_range("command_penalty", command_penalty, 0.0, 1e3),
            record_s=record, setpoint_step=setpoint_step,
            mru=sensor, spreading_s=require_spreading(spreading_s), preview=preview,
            obs_history=int(history), choices=choices,
            mru_band_rad_s=band, mru_gain_window_s=window, mru_history_s=history_s,
        )

    @property
    def n_steps(self) -> int:
        """Control steps in one episode."""
        return int(round(self.episode_s / self.control_dt))

    @property
    def n_sub(self) -> int:
        """Plant steps per control step."""
        return int(round(self.control_dt / self.sim_dt))


def _rao(value: RaoTable | str | os.PathLike[str] | None) -> RaoTable | None:
    if value is None or isinstance(value, RaoTable):
        return value
    if isinstance(value, (str, os.PathLike)):
        path = Path(value)
        if not path.is_file():
            why = "is a directory" if path.is_dir() else "does not exist"
            raise ValueError(f"rao must be a RaoTable or the path of a CSV file; {os.fspath(path)!r} {why}, not a file")
        try:
            return read_rao_csv(path)
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"rao: cannot read {os.fspath(path)!r}: {exc}") from None
    raise ValueError(f"rao must be None (the shipped KCS), a RaoTable or a CSV path, got {type(value).__name__}")


def default_sim_dt(control_dt: float, stochastic_inputs: bool) -> float:
    """The plant step when the user names none.

    The plant is integrated exactly over any step with the command held, so without a
    disturbance or sensor noise one step per control period loses nothing. A disturbance is
    held over each plant step and the noise band reaches 50 rad/s, so with either the plant
    steps at 0.01 s (or the largest divisor of ``control_dt`` below it).
    """
    if not stochastic_inputs or control_dt <= NOISY_SIM_DT:
        return control_dt
    return control_dt / math.ceil(control_dt / NOISY_SIM_DT - 1e-9)


def _validate_randomize(randomize: Mapping[str, Any]
                        ) -> tuple[dict[str, tuple[float, float]], dict[str, tuple[Any, ...]] | None]:
    """The ranges and the parsed choices of a ``randomize`` mapping (ValueError names the key)."""
    if not isinstance(randomize, Mapping):
        raise ValueError(f"randomize must be a mapping from {list(RANDOMIZE_KEYS)} to (low, high) "
                         f"or from {list(RANDOMIZE_CHOICE_KEYS)} to a list of choices")
    out = {}
    choices: dict[str, tuple[Any, ...]] = {}
    for key, bounds in randomize.items():
        if key in RANDOMIZE_CHOICE_KEYS:
            choices[key] = _parse_choices(key, bounds)
            continue
        if key not in RANDOMIZE_KEYS:
            raise ValueError(f"randomize got unknown key {key!r}; allowed: {list(RANDOMIZE_KEYS + RANDOMIZE_CHOICE_KEYS)}")
        try:
            low, high = (require_finite(f"randomize[{key!r}]", b) for b in bounds)
        except (TypeError, ValueError) as exc:
            if "finite" in str(exc):
                raise
            raise ValueError(f"randomize[{key!r}] must be a (low, high) pair, got {bounds!r}") from None
        if low > high:
            raise ValueError(f"randomize[{key!r}] must have low <= high, got {bounds!r}")
        if key not in ("heading_deg", "setpoint_m") and low <= 0:
            raise ValueError(f"randomize[{key!r}] must be > 0, got {bounds!r}")
        out[key] = (low, high)
    return out, (choices or None)


def _parse_choices(key: str, values: Any) -> tuple[Any, ...]:
    """``randomize[key]``'s list of choices, each parsed as the env argument ``key`` parses it."""
    if isinstance(values, (str, bytes, Mapping)) or not hasattr(values, "__iter__") or not list(values):
        raise ValueError(f"randomize[{key!r}] must be a non-empty list of choices, got {values!r}")
    if key == "noise":
        return tuple(_band("randomize['noise']", v, PAPER_NOISE, PAPER_NOISE["low"]) for v in values)
    if key == "mru":
        return tuple(mru_params_from(v) for v in values)
    return tuple(require_spreading(v) for v in values)


def _require_mapping(name: str, value: Any, cls: type) -> None:
    """ValueError unless ``value`` is None or a mapping from ``cls``'s field names."""
    fields = sorted(f.name for f in dataclasses.fields(cls))
    if value is not None and not isinstance(value, Mapping):
        raise ValueError(f"{name} must be None, a {cls.__name__} or a mapping of its fields {fields}; "
                         f"got {type(value).__name__} {value!r}")
    unknown = sorted(map(str, set(value or {}) - set(fields)))
    if unknown:
        raise ValueError(f"{name} got unknown keys {unknown}; allowed: {fields}")


def estimated_bytes(episode_s: float, control_dt: float, sim_dt: float, preview_steps: int, record_s: float) -> int:
    """Upper estimate of the memory one env allocates for an episode, bytes.

    Per control step the signal table and the preview (float64, with the temporaries of their
    evaluation); per plant step the disturbance, noise and setpoint records and their time
    grid; per wave-record sample (``RECORD_DT_S``) the wave components and the synthesised
    elevation and motions (complex). The factors are rounded up from tracemalloc peaks of
    ``reset()`` (tests/test_reliability.py checks the estimate bounds the measured peak).
    """
    n_steps = round(episode_s / control_dt)
    n_plant = n_steps * round(control_dt / sim_dt)
    n_record = math.ceil(record_s / RECORD_DT_S)
    return int(8 * (24 * (n_steps + 1) * (preview_steps + 8) + 8 * (n_plant + 1)) + 400 * n_record)


def _check_memory(episode_s: float, control_dt: float, sim_dt: float, preview_steps: int, record_s: float) -> None:
    need = estimated_bytes(episode_s, control_dt, sim_dt, preview_steps, record_s)
    if need > MEMORY_CAP_BYTES:
        raise ValueError(
            f"episode_s={episode_s:g}, control_dt={control_dt:g}, sim_dt={sim_dt:g}, preview_steps={preview_steps} "
            f"and record_s={record_s:g} need about {need / 2**30:.3g} GiB per env, over the cap of "
            f"{MEMORY_CAP_BYTES / 2**30:g} GiB (ahc_env.envs.config.MEMORY_CAP_BYTES); shorten the episode, "
            "the preview or the record, or use a larger sim_dt"
        )


def _check_heading_coverage(table: RaoTable | None, heading: float,
                            randomize: Mapping[str, tuple[float, float]] | None) -> None:
    """ValueError at construction, not at reset, when a user table leaves headings uncovered."""
    arc = None if table is None else table.uncovered_arc()
    if arc is None:
        return
    checks = [("heading_deg", heading, heading)]
    if randomize and "heading_deg" in randomize:
        checks.append(("randomize['heading_deg']", *randomize["heading_deg"]))
    for name, low, high in checks:
        # the refused open arc (start, end) against [low, high] on the circle
        width = high - low
        lo = low % 360.0
        for start in (arc[0] - 360.0, arc[0], arc[0] + 360.0):
            end = start + (arc[1] - arc[0])
            if lo < end and lo + width > start:
                raise ValueError(
                    f"{name} {(low, high) if low != high else low} reaches headings {arc[0]:g}-{arc[1] % 360:g} deg "
                    f"that the rao table {table.source or ''} does not cover (its headings: {list(table.heading_deg)})"
                )
