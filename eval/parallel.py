"""A forked worker process that runs some classical controllers over prepared scenarios.

The suite hands the slowest controllers (the oracle class: one QP per scenario) to it while the
parent runs the rest. Forking shares the prepared 1 ms signals with the worker without copying
them; the worker only computes and sends back each run's metrics and plot data (small) through a
pipe, and exits if its parent dies. Results are identical to running in the parent.
"""

from __future__ import annotations

import multiprocessing
import os
import traceback
from collections.abc import Iterator
from typing import Any

from eval.policies import PolicyEntry
from eval.runners import Prepared, RunRecord, run_controller


def can_fork() -> bool:
    """Whether this platform can fork (the worker needs it to share the signals)."""
    return "fork" in multiprocessing.get_all_start_methods()


class Worker:
    """Runs every policy of ``policies`` on every prepared scenario in a forked process."""

    def __init__(self, policies: list[PolicyEntry], prepared: list[Prepared], keep_plot: bool) -> None:
        ctx = multiprocessing.get_context("fork")
        self.policies, self.prepared = policies, prepared
        self._recv, send = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=worker_main, args=(policies, prepared, keep_plot, send, os.getpid()),
                                 daemon=True)
        self._proc.start()
        send.close()
        self._left = len(policies) * len(prepared)

    def results(self, block: bool = False) -> Iterator[RunRecord]:
        """The records finished so far (all of them, waiting, with ``block``)."""
        while self._left and (block or self._recv.poll()):
            try:
                msg = self._recv.recv()
            except EOFError:
                self._proc.join(5)
                raise RuntimeError(f"the suite's worker process died (exit code {self._proc.exitcode})") from None
            if msg[0] == "error":
                self._proc.join(5)
                raise RuntimeError(f"the suite's worker process failed:\n{msg[1]}")
            _, j, i, metrics, wall, plot = msg
            self._left -= 1
            yield RunRecord(self.policies[j], self.prepared[i], metrics, wall, plot)
        if not self._left:
            self._proc.join(30)


def worker_main(policies: list[PolicyEntry], prepared: list[Prepared], keep_plot: bool, send: Any,
                parent: int) -> None:
    """The worker's body: run, send ``("done", j, i, metrics, wall, plot)`` per run or ``("error", text)``."""
    try:
        for j, p in enumerate(policies):
            for i, pr in enumerate(prepared):
                if os.getppid() != parent:
                    return
                r = run_controller(p, pr, keep_plot)
                send.send(("done", j, i, r.metrics, r.sim_wall_s, r.plot))
    except (BrokenPipeError, KeyboardInterrupt):
        return
    except BaseException:
        try:
            send.send(("error", traceback.format_exc()))
        except BrokenPipeError:
            pass


__all__ = ["Worker", "can_fork", "worker_main"]
