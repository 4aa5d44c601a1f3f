"""Classical baselines of the study (PD, LQI, MPC, SMC), the causal controllers that see what the
agents see (ff-pd, lqg, mpc-predict, mpc-predict-6s; ff-pd-history and mpc-predict-6s-history
on the heave estimated from its history) and the physical-limit oracle.

``baselines.make("pd")`` builds one by name (case-insensitive); :data:`NAMES` lists them.
``baselines.make("lqi", nominal=WinchParams(...))`` designs it on another nominal model.
Every controller shares the interface of :mod:`baselines.base`.
"""

from __future__ import annotations

from collections.abc import Callable

from ahc_env.plant import WinchParams
from baselines.base import COMMAND_LIMIT, Controller, LoopHistory, LoopInputs, episode_loop_inputs, loop_inputs

# The controllers' modules are imported when one is built, not here: PD and LQI pull in
# python-control, about 1.2 s of start-up that every ``import baselines`` (and so every
# ``ahc-eval`` command, ``list`` and ``leaderboard`` included) would pay without building
# either. Measured with ``python3 -X importtime -c "import baselines"``: 0.33 s cumulative as
# it is; ``control`` alone 1.24 s when the controller modules are imported too (the other
# controller modules and scipy.sparse: under 0.03 s).
Builder = Callable[[WinchParams], Controller]


def _pd(nominal: WinchParams) -> Controller:
    from baselines.pd import PDConfig, PDController
    return PDController(PDConfig(), nominal)


def _lqi(nominal: WinchParams) -> Controller:
    from baselines.lqi import LQIConfig, LQIController
    return LQIController(LQIConfig(), nominal)


def _smc(name: str, **config) -> Builder:
    def build(nominal: WinchParams) -> Controller:
        from baselines.smc import SMCConfig, SMCController
        return SMCController(SMCConfig(**config), nominal, name=name)
    return build


def _mpc(name: str) -> Builder:
    def build(nominal: WinchParams) -> Controller:
        from baselines.mpc import make_mpc
        return make_mpc(name, nominal)
    return build


def _ff_pd(nominal: WinchParams) -> Controller:
    from baselines.ff_pd import FFPDController
    return FFPDController(nominal=nominal)


def _ff_pd_history(nominal: WinchParams) -> Controller:
    from baselines.ff_pd import HISTORY_CONFIG, FFPDController
    return FFPDController(HISTORY_CONFIG, nominal=nominal, name="ff-pd-history")


def _lqg(nominal: WinchParams) -> Controller:
    from baselines.lqg import LQGController
    return LQGController(nominal=nominal)


def _mpc_predict(name: str) -> Builder:
    def build(nominal: WinchParams) -> Controller:
        from baselines.lqg import LQGConfig
        from baselines.mpc_predict import CONFIGS, ESTIMATORS, MPCPredictController
        return MPCPredictController(CONFIGS[name], ESTIMATORS.get(name, LQGConfig()), nominal=nominal)
    return build


def _oracle(nominal: WinchParams) -> Controller:
    # The oracle's class is to know the truth: it reads each run's true plant and has no use
    # for a nominal model.
    from baselines.oracle import OracleController
    return OracleController()


_REGISTRY: dict[str, Builder] = {
    "pd": _pd,
    "lqi": _lqi,
    "mpc": _mpc("mpc"),
    "mpc-causal": _mpc("mpc-causal"),
    "mpc-tuned": _mpc("mpc-tuned"),
    "smc": _smc("smc"),
    "smc-eq37": _smc("smc-eq37", divide_by_ca3b=False),
    "smc-fd": _smc("smc-fd", derivatives="finite-difference"),
    "oracle": _oracle,
    # causal: the MRU's samples up to now, a predictor identified from them (ahc_env.sensors.predictor)
    "ff-pd": _ff_pd,
    "ff-pd-history": _ff_pd_history,
    "lqg": _lqg,
    "mpc-predict": _mpc_predict("mpc-predict"),
    "mpc-predict-6s": _mpc_predict("mpc-predict-6s"),
    "mpc-predict-6s-history": _mpc_predict("mpc-predict-6s-history"),
}
#: Registered controller names.
NAMES = tuple(_REGISTRY)


def make(name: str, nominal: WinchParams | None = None) -> Controller:
    """The controller registered as ``name`` (case-insensitive), tuned as the paper did.

    Parameters
    ----------
    name : str
        One of :data:`NAMES`.
    nominal : WinchParams, optional
        The model the controller designs on (default: the paper's winch, ``WinchParams()``).
        The oracle ignores it: it knows each run's true plant.
    """
    key = str(name).lower()
    if key not in _REGISTRY:
        raise ValueError(f"unknown controller {name!r}; valid names: {', '.join(NAMES)}")
    if nominal is None:
        nominal = WinchParams()
    elif not isinstance(nominal, WinchParams):
        raise ValueError(f"nominal must be a WinchParams or None, got {type(nominal).__name__}")
    return _REGISTRY[key](nominal)


__all__ = ["COMMAND_LIMIT", "Controller", "LoopHistory", "LoopInputs", "NAMES", "episode_loop_inputs",
           "loop_inputs", "make"]
