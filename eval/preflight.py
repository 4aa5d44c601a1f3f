"""What is checked before any run starts or any database is touched.

A suite that fails after minutes of work, or writes a half-filled store, loses what the user
asked for; everything that can be known up front is refused up front, each in one line naming
it: each policy resolved once and fitted to every scenario's spaces, the env's own checks on the
duration, the memory the 1 ms signals need, and the report folder tried for writing.
"""

from __future__ import annotations

import os
import tempfile
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from eval.policies import PolicyEntry, check_policy_spaces, resolve_policy
from eval.runners import check_suite_memory


def resolve_policies(policy_specs: Sequence[str | PolicyEntry], scenarios: Sequence[Any],
                     trust: bool = False) -> list[PolicyEntry]:
    """Policies by spec (resolved entries pass through), each name once, each learned one
    fitted to every scenario's spaces; ``trust`` as :func:`eval.policies.resolve_policy`."""
    policies = [p if isinstance(p, PolicyEntry) else resolve_policy(p, trust=trust) for p in policy_specs]
    twice = sorted(n for n, k in Counter(p.name for p in policies).items() if k > 1)
    if twice:
        raise ValueError(f"policies given twice: {', '.join(twice)}")
    for p in policies:
        if not p.is_controller:
            for sc in scenarios:
                check_policy_spaces(p, sc)
    return policies


def preflight(policy_specs: Sequence[str | PolicyEntry], scenarios: Sequence[Any], duration_s: float,
              trust: bool = False) -> list[PolicyEntry]:
    """:func:`resolve_policies`, the env's own checks on ``duration_s`` (its memory cap) and the
    memory of the suite's 1 ms signals, before any database is touched or any run starts."""
    policies = resolve_policies(policy_specs, scenarios, trust)
    for sc in scenarios:
        sc.config(duration_s)
    check_suite_memory(len(scenarios), duration_s, any(not p.is_controller for p in policies))
    return policies


def check_out_dir(out: str | os.PathLike[str]) -> Path:
    """``--out`` as a folder that exists or can be made, and can be written: checked before any
    run, so that a suite's report is never lost to a bad path after the work is done."""
    path = Path(out)
    if path.exists() and not path.is_dir():
        raise ValueError(f"--out {os.fspath(path)!r} is a file, not a folder; give a folder for the report")
    probe = path
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise ValueError(f"--out {os.fspath(path)!r}: {os.fspath(probe)!r} is a file, not a folder")
    try:  # os.access says yes to root on a read-only mount: try it
        fd, name = tempfile.mkstemp(prefix=".ahc-eval-probe-", dir=probe)
        os.close(fd)
        os.unlink(name)
    except OSError as exc:
        raise ValueError(f"--out {os.fspath(path)!r}: cannot write in {os.fspath(probe)!r} ({exc.strerror})") from None
    return path
