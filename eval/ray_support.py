"""Ray, the optional executor: a clear error without it, and one way to connect.

``pip install -e ".[ray]"`` installs it. :func:`ray_init` starts a local instance (``address``
None) or connects to a cluster (``"auto"`` or ``"ray://host:port"``); an address that cannot be
reached is reported in one line, as a ``ValueError``, before any work starts.
"""

from __future__ import annotations

import importlib.util
import os
import socket
from typing import Any

#: The extra that installs Ray.
RAY_EXTRA = 'pip install -e ".[ray]"'
#: Seconds to wait for a cluster before calling its address unreachable.
CONNECT_TIMEOUT_S = 5.0


def require_ray(who: str) -> None:
    """``ValueError`` naming the extra when Ray is not installed."""
    if importlib.util.find_spec("ray") is None:
        raise ValueError(f"{who} needs Ray, an optional extra: {RAY_EXTRA}")


def _check_address(address: str) -> None:
    """Refuse a malformed address, and one whose port does not answer, in one line.

    Ray itself retries an unreachable head for minutes; a plain TCP connect says it at once.
    """
    if address == "auto":
        return
    hostport = address[len("ray://"):] if address.startswith("ray://") else address
    host, sep, port = hostport.rpartition(":")
    if not sep or not host or not port.isdigit():
        raise ValueError(f"--ray-address {address!r} is not auto, ray://host:port or host:port")
    try:
        socket.create_connection((host.strip("[]"), int(port)), timeout=CONNECT_TIMEOUT_S).close()
    except OSError as exc:
        raise ValueError(f"--ray-address {address!r}: nothing answers at {host}:{port} ({exc.strerror or exc})") from None


def ray_init(address: str | None = None, num_cpus: int | None = None) -> Any:
    """Start or join Ray once per process (a second call reuses the connection)."""
    require_ray("--executor ray")
    import ray  # lazy: Ray is an optional extra

    if address is not None:
        _check_address(address)
    if ray.is_initialized():
        return ray
    # The workers import this project: make them find it the way this process does.
    env = {"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in (os.environ.get("PYTHONPATH"), os.getcwd()) if p)}}
    os.environ.setdefault("RAY_ACCEL_ENV_VAR_OVERRIDE_ON_ZERO", "0")
    kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False, "runtime_env": env}
    try:
        if address is None:
            ray.init(num_cpus=num_cpus, **kwargs)
        else:
            ray.init(address=address, **kwargs)
    except (ConnectionError, RuntimeError, TimeoutError, ValueError) as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise ValueError(f"--ray-address {address!r}: cannot connect to Ray ({first})") from None
    return ray
