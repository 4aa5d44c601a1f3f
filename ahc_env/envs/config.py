"""Validated configuration of AHC-v0: one frozen dataclass that every env argument lands in."""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from ahc_env._validation import require_finite, require_in_range, require_positive
from ahc_env.plant import WinchParams
from ahc_env.sea.noise import PAPER_DISTURBANCE, PAPER_NOISE, FlatBand
from ahc_env.sea.spectra import SEA_STATES, SeaState, sea_state_from
from ahc_env.vessel.motion import CraneGeometry
from ahc_env.vessel.rao import RaoTable, read_rao_csv

#: Keys a domain-randomisation mapping may hold, each a ``(low, high)`` range drawn uniformly.
RANDOMIZE_KEYS = ("hs_m", "tp_s", "heading_deg", "payload_mass_kg", "setpoint_m")
#: Plant step when a disturbance or sensor noise is on (they are held over it), s.
NOISY_SIM_DT = 0.01
#: Step of the wave record the env draws its signals from (the study's 0.1 s).
RECORD_DT_S = 0.1
#: What the preview slots hold: the true future net heave, or the causal predictor's forecast of
#: it from the MRU samples seen so far (baselines.predictor), which keeps an agent causal.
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
    preview: str = "true"

    @classmethod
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
        preview: str = "true",
    ) -> "AHCConfig":
        """Parse and validate the env's keyword arguments (ValueError names the argument)."""
        sea = sea_state_from(sea_state)
        heading = require_in_range("heading_deg", heading_deg, -360.0, 360.0, "deg") % 360.0
        episode = require_positive("episode_s", episode_s, "s")
        control = require_positive("control_dt", control_dt, "s")
        disturbance_band = _band("disturbance", disturbance, {"paper": PAPER_DISTURBANCE}, PAPER_DISTURBANCE)
        noise_band = _band("noise", noise, PAPER_NOISE, PAPER_NOISE["low"])
        if sim_dt is None:
            sim_dt = default_sim_dt(control, disturbance_band is not None or noise_band is not None)
        sim = require_positive("sim_dt", sim_dt, "s")
        ratio = control / sim
        if sim > control or abs(ratio - round(ratio)) > 1e-9 * ratio:
            raise ValueError(f"control_dt ({control}) must be a whole multiple of sim_dt ({sim})")
        if episode < control:
            raise ValueError(f"episode_s ({episode}) must be at least one control_dt ({control})")

        if isinstance(winch, WinchParams):
            params = winch
        else:
            params = WinchParams().with_overrides(**dict(winch or {}))
        if payload_mass is not None:
            params = params.with_overrides(payload_mass_kg=require_positive("payload_mass", payload_mass, "kg"))
        if isinstance(crane, CraneGeometry):
            geometry = crane
        else:
            names = {f.name for f in dataclasses.fields(CraneGeometry)}
            unknown = sorted(set(crane or {}) - names)
            if unknown:
                raise ValueError(f"crane got unknown keys {unknown}; allowed: {sorted(names)}")
            geometry = CraneGeometry(**dict(crane or {}))

        if int(preview_steps) != preview_steps or preview_steps < 0:
            raise ValueError(f"preview_steps must be a non-negative integer, got {preview_steps!r}")
        if preview not in PREVIEW_SOURCES:
            raise ValueError(f"preview must be one of {list(PREVIEW_SOURCES)}, got {preview!r}")
        if preview == "predicted" and preview_steps == 0:
            raise ValueError('preview="predicted" needs preview_steps >= 1 (the forecast fills the preview slots)')
        preview_source = preview
        preview = require_positive("preview_dt", preview_dt, "s")
        if randomize is not None:
            randomize = _validate_randomize(randomize)
        if setpoint_step is not None:
            try:
                t_on, t_off, height = (float(v) for v in setpoint_step)
            except (TypeError, ValueError):
                raise ValueError(f"setpoint_step must be (t_on_s, t_off_s, height_m), got {setpoint_step!r}") from None
            if not (0 <= t_on < t_off and all(map(math.isfinite, (t_on, t_off, height)))):
                raise ValueError(f"setpoint_step needs 0 <= t_on_s < t_off_s and a finite height, got {setpoint_step!r}")
            setpoint_step = (t_on, t_off, height)
        record = max(require_positive("record_s", record_s, "s"), episode + preview * preview_steps + 1.0)
        record = math.ceil(record / RECORD_DT_S - 1e-9) * RECORD_DT_S
        return cls(
            sea_state=sea, heading_deg=heading, episode_s=episode, control_dt=control, sim_dt=sim,
            disturbance=disturbance_band, noise=noise_band,
            winch=params, crane=geometry, rao=_rao(rao),
            command_scale=require_positive("command_scale", command_scale),
            preview_steps=int(preview_steps), preview_dt=preview, randomize=randomize,
            rope_travel_m=require_positive("rope_travel_m", rope_travel_m, "m"),
            command_penalty=require_in_range("command_penalty", command_penalty, 0.0, 1e3),
            record_s=record, setpoint_step=setpoint_step, preview=preview_source,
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
        return read_rao_csv(value)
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


def _validate_randomize(randomize: Mapping[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    if not isinstance(randomize, Mapping):
        raise ValueError(f"randomize must be a mapping from {list(RANDOMIZE_KEYS)} to (low, high)")
    out = {}
    for key, bounds in randomize.items():
        if key not in RANDOMIZE_KEYS:
            raise ValueError(f"randomize got unknown key {key!r}; allowed: {list(RANDOMIZE_KEYS)}")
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
    return out
