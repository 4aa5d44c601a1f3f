"""Classical baselines of the study (PD, LQI, MPC, SMC), the causal controllers that see what the
agents see (ff-pd, lqg, mpc-predict) and the physical-limit oracle.

``baselines.make("pd")`` builds one by name (case-insensitive); :data:`NAMES` lists them.
Every controller shares the interface of :mod:`baselines.base`.
"""

from __future__ import annotations

from collections.abc import Callable

from baselines.base import COMMAND_LIMIT, Controller, LoopHistory, LoopInputs, episode_loop_inputs, loop_inputs


def _pd() -> Controller:
    from baselines.pd import PDController
    return PDController()


def _lqi() -> Controller:
    from baselines.lqi import LQIController
    return LQIController()


def _smc(name: str, **config) -> Callable[[], Controller]:
    def build() -> Controller:
        from baselines.smc import SMCConfig, SMCController
        return SMCController(SMCConfig(**config), name=name)
    return build


def _mpc(name: str) -> Callable[[], Controller]:
    def build() -> Controller:
        from baselines.mpc import make_mpc
        return make_mpc(name)
    return build


def _ff_pd() -> Controller:
    from baselines.ff_pd import FFPDController
    return FFPDController()


def _lqg() -> Controller:
    from baselines.lqg import LQGController
    return LQGController()


def _mpc_predict() -> Controller:
    from baselines.mpc_predict import MPCPredictController
    return MPCPredictController()


def _oracle() -> Controller:
    from baselines.oracle import OracleController
    return OracleController()


_REGISTRY: dict[str, Callable[[], Controller]] = {
    "pd": _pd,
    "lqi": _lqi,
    "mpc": _mpc("mpc"),
    "mpc-causal": _mpc("mpc-causal"),
    "mpc-tuned": _mpc("mpc-tuned"),
    "smc": _smc("smc"),
    "smc-eq37": _smc("smc-eq37", divide_by_ca3b=False),
    "smc-fd": _smc("smc-fd", derivatives="finite-difference"),
    "oracle": _oracle,
    # causal: the MRU's samples up to now, a predictor identified from them (baselines.predictor)
    "ff-pd": _ff_pd,
    "lqg": _lqg,
    "mpc-predict": _mpc_predict,
}
#: Registered controller names.
NAMES = tuple(_REGISTRY)


def make(name: str) -> Controller:
    """The controller registered as ``name`` (case-insensitive), tuned as the paper did."""
    key = str(name).lower()
    if key not in _REGISTRY:
        raise ValueError(f"unknown controller {name!r}; valid names: {', '.join(NAMES)}")
    return _REGISTRY[key]()


__all__ = ["COMMAND_LIMIT", "Controller", "LoopHistory", "LoopInputs", "NAMES", "episode_loop_inputs",
           "loop_inputs", "make"]
