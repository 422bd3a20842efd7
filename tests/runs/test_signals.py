"""hppo.runs.signals.handling: handlers for a block, put back after it, main thread only."""

from __future__ import annotations

import signal
import threading
from typing import Any

from hppo.runs.signals import STOP_SIGNALS, Signals, handling


def test_handlers_are_installed_for_the_block_and_the_previous_ones_put_back() -> None:
    before = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    got: list[int] = []

    def mine(signum: int, frame: Any) -> None:
        got.append(signum)

    with handling(dict.fromkeys(STOP_SIGNALS, mine)) as previous:
        assert previous == before
        assert all(signal.getsignal(s) is mine for s in STOP_SIGNALS)
        signal.raise_signal(signal.SIGTERM)
    assert got == [signal.SIGTERM]
    assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == before


def test_off_the_main_thread_nothing_is_installed() -> None:
    seen: dict[str, Any] = {}

    def worker() -> None:
        with handling({signal.SIGTERM: lambda s, f: None}) as previous:
            seen["previous"] = previous
        with Signals() as signals:
            seen["installed"] = signals.installed

    before = signal.getsignal(signal.SIGTERM)
    t = threading.Thread(target=worker)
    t.start()
    t.join()
    assert seen == {"previous": {}, "installed": {}}
    assert signal.getsignal(signal.SIGTERM) is before


def test_train_signals_record_and_restore() -> None:
    before = signal.getsignal(signal.SIGTERM)
    with Signals() as signals:
        assert signal.SIGTERM in signals.installed
        signal.raise_signal(signal.SIGTERM)
        assert signals.pending is not None and signals.pending.signum == signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before
