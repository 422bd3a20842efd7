"""Signals during a run end training at the next step with a checkpoint.

Ctrl-C, SIGTERM and a scheduler's preemption signal end training at the next step with a
checkpoint, instead of killing it mid-write. :func:`handling` is the one way a command
installs handlers for a while (train's :class:`Signals`; compare forwarding Ctrl-C and
SIGTERM to its training workers).
"""

from __future__ import annotations

import contextlib
import functools
import signal
import threading
from collections.abc import Callable, Iterator, Mapping
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from stable_baselines3.common.callbacks import BaseCallback

#: what stops a run: Ctrl-C and SIGTERM (SLURM's and ``timeout``'s)
STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM)


@contextlib.contextmanager
def handling(handlers: Mapping[int, Callable[[int, Any], Any]]) -> Iterator[dict[int, Any]]:
    """``handlers`` (signal -> handler) installed for the block.

    The previous ones are put back after it; yields the previous ones.  Off the main thread
    (Hydra's joblib workers), where Python installs no handler, nothing is installed (and
    an empty dict yielded).
    """
    if threading.current_thread() is not threading.main_thread():
        yield {}
        return
    previous = {s: signal.signal(s, h) for s, h in handlers.items()}
    try:
        yield previous
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


class Terminated(KeyboardInterrupt):
    """A signal during training, handled as Ctrl-C.

    SIGTERM from SLURM or ``timeout``, or submitit's preemption signal.  ``chain`` is the
    handler to call once the run is saved.
    """

    def __init__(self, signum: int, chain: Any = None) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum, self.chain = signum, chain


def _submitit_signal() -> int | None:
    """Inside a submitit job, its preemption / time-out signal (USR2 unless configured)."""
    try:
        import submitit

        if not submitit.JobEnvironment().activated():
            return None
        return int(submitit.JobEnvironment._usr_sig())
    except Exception:  # not installed, or not a submitit job
        return None


class Signals:
    """Ctrl-C, SIGTERM and (in a submitit job) its preemption signal during a training run.

    The handler only records the signal (``pending``); while PPO learns a
    callback (:meth:`callback`) then ends ``learn`` at the next step, which
    :func:`hppo.commands.train._learn` turns into a checkpoint.  Nothing is raised inside the
    compiled env or torch (an exception raised from a signal handler there
    surfaces as a ``SystemError``).  A second Ctrl-C raises KeyboardInterrupt
    at once.  Before learning (set-up) a signal means training does not start;
    after it (the final evaluation and summary) the complete run finishes.
    submitit ignores SIGTERM in its jobs (on SLURM a preemption's SIGTERM is
    followed by its signal) and requeues on its signal: that handler is kept
    and called after the checkpoint (:func:`hppo.commands.train.run_train`), so the job is
    requeued and continues from it.  Off the main thread (Hydra's joblib
    workers) nothing is installed.
    """

    def __init__(self) -> None:
        self.installed: dict[int, Any] = {}
        self.pending: Terminated | None = None
        self._stack = contextlib.ExitStack()

    def __enter__(self) -> Signals:
        """Install the handlers (on the main thread; a Ctrl-C handler someone else set stays)."""
        if threading.current_thread() is not threading.main_thread():
            return self
        preempt = _submitit_signal()
        handlers: dict[int, Callable[[int, Any], Any]] = {}
        for signum in [signal.SIGINT, signal.SIGTERM if preempt is None else preempt]:
            chain = signal.getsignal(signum)
            if signum == signal.SIGINT and chain is not signal.default_int_handler:
                continue  # Ctrl-C ignored (a background job) or someone else's: leave it
            handlers[signum] = functools.partial(
                self._handle, chain=chain if callable(chain) else None
            )
        self.installed = self._stack.enter_context(handling(handlers))
        return self

    def _handle(self, signum: int, frame: Any, chain: Any = None) -> None:
        if signum == signal.SIGINT and self.pending is not None:
            raise KeyboardInterrupt  # the second Ctrl-C: stop now
        self.pending = self.pending or Terminated(
            signum, None if signum == signal.SIGINT else chain
        )

    def callback(self) -> BaseCallback:
        """Ends ``learn`` at the first step after a signal."""
        from stable_baselines3.common.callbacks import BaseCallback

        signals = self

        class StopOnSignal(BaseCallback):
            def _on_step(self) -> bool:
                return signals.pending is None

        return StopOnSignal()

    def __exit__(self, *exc: Any) -> None:
        """Put the previous handlers back."""
        self._stack.close()


def signal_name(e: BaseException | None) -> str | None:
    """The name of the signal that ended training (``SIGINT`` for Ctrl-C), or None."""
    if e is None:
        return None
    return signal.Signals(e.signum).name if isinstance(e, Terminated) else "SIGINT"
