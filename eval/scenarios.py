"""The named, versioned, seeded scenarios every policy is scored on.

A scenario fixes the sea, the vessel heading, the winch, the disturbance, the sensor noise, the
motion sensor and an optional payload offset; its seed fixes the realisation.

Suite versions. v1 (:data:`PAPER_SCENARIOS`): the paper's three seas, disturbance, noise and
offsets and six robustness conditions, 15 scenarios. v2 (:data:`SUITE_VERSION`) adds
:data:`HARD_SCENARIOS`, "real sensors and hard seas": the realistic MRU (``mru="realistic"``),
a long swell, short-crested waves and seas that saturate the swash. The 15 are unchanged (same
conditions, same version, same results bit for bit), so rows of a v1 run stay comparable.

Evaluation seeds live in their own ``SeedSequence`` space (:data:`EVAL_ENTROPY`), apart from the
seeds ``reset(seed=...)`` gives training episodes, so no training episode replays an evaluation
sea.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ahc_env.envs.config import AHCConfig
from ahc_env.envs.episode import Episode, draw_episode
from ahc_env.metrics import SCORED_S, WARMUP_S, score_window
from ahc_env.sea.spectra import sea_state_from

#: Root entropy of evaluation seeds (training seeds never pass through it).
EVAL_ENTROPY = 0xA4C_2026
#: Plant step of every scored run: the study's controllers run at 1 kHz.
EVAL_SIM_DT = 1e-3
#: The study's record length (10000 s at 0.1 s); each scenario draws one and scores its start.
EVAL_RECORD_S = 10000.0
#: Commanded payload offset of the offset-tracking scenarios (Fig. 13): on, off, height.
OFFSET_STEP = (300.0, 600.0, 1.0)


@dataclass(frozen=True)
class Scenario:
    """One named test condition.

    Attributes
    ----------
    name : str
    description : str
    env_kwargs : dict
        ``AHC-v0`` arguments that define the condition (sea, heading, noise, winch...).
    version : int
        Bumped whenever the condition changes, so stored results stay comparable.
    """

    name: str
    description: str
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    version: int = 1

    def config(self, scored_s: float = SCORED_S, control_dt: float = 0.05, **agent_kwargs: Any) -> AHCConfig:
        """The env configuration of a run scoring ``scored_s`` seconds after the
        :data:`~ahc_env.metrics.WARMUP_S` start-up."""
        kwargs = {**self.env_kwargs, **agent_kwargs}
        return AHCConfig.from_kwargs(
            episode_s=WARMUP_S + scored_s, control_dt=control_dt, sim_dt=EVAL_SIM_DT,
            record_s=max(EVAL_RECORD_S, WARMUP_S + scored_s + 100.0), rope_travel_m=1e3, **kwargs,
        )

    def episode(self, seed: int = 0, scored_s: float = SCORED_S, config: AHCConfig | None = None) -> Episode:
        """The scenario's exogenous signals for evaluation seed ``seed``.

        The sea, disturbance and noise depend on the seed and the condition only, not on the
        policy's control period or preview, so every policy faces the same signals.
        """
        return draw_episode(config or self.config(scored_s), eval_seed(seed))

    def window(self, scored_s: float = SCORED_S) -> tuple[float, float]:
        """The scored window, :func:`ahc_env.metrics.score_window`, s."""
        return score_window(scored_s)


def eval_seed(seed: int) -> np.random.SeedSequence:
    """The ``SeedSequence`` of evaluation seed ``seed`` (all scenarios share it: the moderate,
    disturbance, noise and offset scenarios face the same sea)."""
    if int(seed) != seed or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.SeedSequence([EVAL_ENTROPY, int(seed)])


def _build() -> dict[str, Scenario]:
    s: list[Scenario] = [
        Scenario("slight", "Hs 1.5 m, Tp 6 s, 135 deg (Table 4)", {"sea_state": "slight"}),
        Scenario("moderate", "Hs 4 m, Tp 9 s, 135 deg (Table 5)", {"sea_state": "moderate"}),
        Scenario("rough", "Hs 5.9 m, Tp 12 s, 135 deg (Table 6)", {"sea_state": "rough"}),
        Scenario("disturbance", "moderate + rope disturbance 1e-3 on 0-0.5 rad/s (5.2)",
                 {"sea_state": "moderate", "disturbance": "paper"}),
        Scenario("noise-low", "moderate + encoder noise 1e-6 on 3.14-50 rad/s (5.3.1)",
                 {"sea_state": "moderate", "noise": "low"}),
        Scenario("noise-high", "moderate + encoder noise 1e-3 on 3.14-50 rad/s (5.3.2)",
                 {"sea_state": "moderate", "noise": "high"}),
    ]
    for heading in (90, 135, 180):
        s.append(Scenario(f"offset-{heading}", f"moderate, {heading} deg, 1 m payload offset 300-600 s (Fig. 13)",
                          {"sea_state": "moderate", "heading_deg": float(heading), "setpoint_step": OFFSET_STEP}))
    s += [
        Scenario("payload-500", "moderate, payload 500 kg", {"sea_state": "moderate", "payload_mass": 500.0}),
        Scenario("payload-2000", "moderate, payload 2000 kg", {"sea_state": "moderate", "payload_mass": 2000.0}),
        Scenario("friction-low", "moderate, viscous friction -30%",
                 {"sea_state": "moderate", "winch": {"viscous_friction": 0.7e4}}),
        Scenario("friction-high", "moderate, viscous friction +30%",
                 {"sea_state": "moderate", "winch": {"viscous_friction": 1.3e4}}),
        Scenario("bulk-low", "moderate, oil bulk modulus -30%",
                 {"sea_state": "moderate", "winch": {"bulk_modulus_pa": 0.7 * 1.8e9}}),
        Scenario("bulk-high", "moderate, oil bulk modulus +30%",
                 {"sea_state": "moderate", "winch": {"bulk_modulus_pa": 1.3 * 1.8e9}}),
    ]
    s += [
        Scenario("mru-moderate", "moderate, heave from the realistic MRU (causal policies see the sensor)",
                 {"sea_state": "moderate", "mru": "realistic"}),
        Scenario("mru-rough", "rough, heave from the realistic MRU",
                 {"sea_state": "rough", "mru": "realistic"}),
        Scenario("swell", "swell Hs 2.5 m, Tp 16 s, 135 deg, realistic MRU",
                 {"sea_state": {"Hs": 2.5, "Tp": 16.0}, "mru": "realistic"}),
        Scenario("short-crested", "moderate, short-crested (cos-2s spreading, s 10), realistic MRU",
                 {"sea_state": "moderate", "spreading_s": 10.0, "mru": "realistic"}, version=2),
        Scenario("beam-saturation", "Hs 5 m, Tp 10.5 s, 100 deg: roll drives the swash to its stops",
                 {"sea_state": {"Hs": 5.0, "Tp": 10.5}, "heading_deg": 100.0}),
        Scenario("rough-beam", "rough, beam sea (90 deg)", {"sea_state": "rough", "heading_deg": 90.0}),
    ]
    return {sc.name: sc for sc in s}


#: Version of the suite (the set of named scenarios): 1 had the 15 of :data:`PAPER_SCENARIOS`,
#: 2 adds the 6 of :data:`HARD_SCENARIOS`.
SUITE_VERSION = 2
SCENARIOS: dict[str, Scenario] = _build()
#: Suite v1: the paper's conditions and the robustness set (15 scenarios).
PAPER_SCENARIOS = tuple(SCENARIOS)[:15]
#: Added in suite v2: real sensors and hard seas (6 scenarios).
HARD_SCENARIOS = tuple(SCENARIOS)[15:]
#: The paper's three sea states, in table order.
SEA_STATE_SCENARIOS = ("slight", "moderate", "rough")


def get_scenario(name: str, **overrides: Any) -> Scenario:
    """The scenario ``name`` with optional condition overrides (``hs``, ``tp``, ``heading``,
    ``payload_mass``); an override renames it ``name+custom``."""
    key = str(name).lower()
    if key not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; valid names: {', '.join(SCENARIOS)}")
    base = SCENARIOS[key]
    given = {k: v for k, v in overrides.items() if v is not None}
    if not given:
        return base
    unknown = sorted(set(given) - {"hs", "tp", "heading", "payload_mass"})
    if unknown:
        raise ValueError(f"unknown scenario overrides {unknown}; allowed: hs, tp, heading, payload_mass")
    kwargs = dict(base.env_kwargs)
    if "hs" in given or "tp" in given:
        sea = sea_state_from(kwargs.get("sea_state", "moderate"))
        kwargs["sea_state"] = {"Hs": given.get("hs", sea.hs_m), "Tp": given.get("tp", sea.tp_s)}
    if "heading" in given:
        kwargs["heading_deg"] = float(given["heading"])
    if "payload_mass" in given:
        kwargs["payload_mass"] = float(given["payload_mass"])
    desc = ", ".join(f"{k}={v}" for k, v in sorted(given.items()))
    return Scenario(f"{base.name}+custom", f"{base.description}; {desc}", kwargs, base.version)
