"""A forked worker process that runs some classical controllers over prepared scenarios.

The suite hands the slowest controllers (the oracle class: one QP per scenario) to it while the
parent runs the rest. Forking shares the prepared 1 ms signals with the worker without copying
them; the worker only computes and sends back each run's metrics and plot data (small) through a
pipe. Results are identical to running in the parent.

No worker outlives its parent: on Linux the kernel kills it when the parent dies (``prctl
(PR_SET_PDEATHSIG, SIGKILL)``, so ``kill -9`` of ``ahc-eval`` leaves no orphan); elsewhere it
polls ``getppid`` between runs, and a ``send`` to a dead parent fails (the worker closes its
copy of the pipe's reading end) instead of blocking forever. The parent ends its workers on
any exit (:func:`terminate_all`, called by ``ahc-eval`` on SIGINT/SIGTERM; daemonic workers are
also ended by multiprocessing at interpreter exit). The worker writes nothing to the database:
every finished row is written by the parent, one row per transaction.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import multiprocessing
import os
import signal
import sys
import traceback
import weakref
from collections.abc import Iterator
from typing import Any

from eval.policies import PolicyEntry
from eval.runners import Prepared, RunRecord, run_controller


def can_fork() -> bool:
    """Whether this platform can fork (the worker needs it to share the signals)."""
    return "fork" in multiprocessing.get_all_start_methods()


#: ``prctl`` option: the signal the kernel sends this process when its parent dies (linux/prctl.h).
PR_SET_PDEATHSIG = 1
#: Seconds :meth:`Worker.close` waits for a worker to end after SIGTERM before SIGKILL.
TERMINATE_WAIT_S = 2.0
_LIVE: "weakref.WeakSet[Worker]" = weakref.WeakSet()


def die_with_parent() -> bool:
    """Ask the kernel to SIGKILL this process when its parent dies (Linux); whether it could."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        return libc.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0
    except (OSError, AttributeError):
        return False


def terminate_all() -> None:
    """End every worker this process started that is still running."""
    for worker in list(_LIVE):
        worker.close()


class Worker:
    """Runs every policy of ``policies`` on every prepared scenario in a forked process."""

    def __init__(self, policies: list[PolicyEntry], prepared: list[Prepared], keep_plot: bool) -> None:
        ctx = multiprocessing.get_context("fork")
        self.policies, self.prepared = policies, prepared
        self._recv, send = ctx.Pipe(duplex=False)
        self._proc = ctx.Process(target=worker_main, args=(policies, prepared, keep_plot, send, os.getpid(),
                                                           self._recv), daemon=True)
        self._proc.start()
        send.close()
        self._left = len(policies) * len(prepared)
        _LIVE.add(self)

    @property
    def pid(self) -> int | None:
        """The worker's process id."""
        return self._proc.pid

    def fileno(self) -> int:
        """The parent's (reading) end of the result pipe, for ``select``/``poll``."""
        return self._recv.fileno()

    def close(self) -> None:
        """End the worker (SIGTERM, then SIGKILL after :data:`TERMINATE_WAIT_S`) and its pipe."""
        if self._proc.is_alive():
            self._proc.terminate()
            self._proc.join(TERMINATE_WAIT_S)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(TERMINATE_WAIT_S)
        self._recv.close()
        _LIVE.discard(self)

    def __del__(self) -> None:
        try:
            if self._proc.is_alive():
                self._proc.kill()
        except (AttributeError, ValueError, AssertionError):
            pass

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
            _LIVE.discard(self)


def worker_main(policies: list[PolicyEntry], prepared: list[Prepared], keep_plot: bool, send: Any,
                parent: int, parent_end: Any = None) -> None:
    """The worker's body: run, send ``("done", j, i, metrics, wall, plot)`` per run or ``("error", text)``.

    ``parent_end`` is the parent's (reading) end of the pipe, inherited by the fork: closed here
    so that a send after the parent's death fails rather than blocking on a pipe nobody reads.
    """
    die_with_parent()
    # The parent's handlers (ahc-eval turns SIGTERM into KeyboardInterrupt) are not the worker's:
    # SIGTERM ends it at once, and a terminal's Ctrl-C is the parent's to handle (it ends us).
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent_end is not None:
        parent_end.close()
    if os.getppid() != parent:  # the parent died before prctl took effect
        return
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


__all__ = ["PR_SET_PDEATHSIG", "Worker", "can_fork", "die_with_parent", "terminate_all", "worker_main"]
