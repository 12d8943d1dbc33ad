"""The record of a run's faults (summary.json ``events``, ``restarts``,
``trial_reruns``) and the deferral of SIGINT/SIGTERM while a critical section runs:
state the orchestrator owns from its start and its :class:`.supervision.Supervisor`
writes while the graph runs.
"""
from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field
from typing import Any, Iterator

from .console import print_fault


class SignalDeferral:
    """SIGINT/SIGTERM deferred while a critical section runs (opening or closing a bag,
    starting a node process, shutting down): no bag is left half-written and no started
    process is left untracked.
    """

    def __init__(self) -> None:
        self.critical = 0                    # nesting depth of the critical sections
        self.pending: int | None = None      # the signal deferred by one

    def interrupt(self, signum: int) -> None:
        """Body of a signal handler (main thread): raise KeyboardInterrupt now, or when
        the critical section ends.
        """
        if self.critical:
            self.pending = signum
            return
        raise KeyboardInterrupt(f'signal {signum}')

    @contextlib.contextmanager
    def uninterruptible(self) -> Iterator[None]:
        """A critical section: a signal inside it is raised when it ends."""
        self.critical += 1
        try:
            yield
        finally:
            self.critical -= 1
        if not self.critical and self.pending is not None:
            raise KeyboardInterrupt(f'signal {self.pending}')


@dataclass
class FaultRecord:
    """The faults of a run and what was done about them (summary.json ``events``,
    ``restarts``, ``trial_reruns``); ``current_trial``: the trial an event belongs to.
    """

    console: Any
    events: list[dict[str, Any]] = field(default_factory=list)
    restarts: dict[str, int] = field(default_factory=dict)       # restarts per node
    trial_reruns: dict[int, int] = field(default_factory=dict)   # reruns per trial
    current_trial: int | None = None
    t_start: float = field(default_factory=time.monotonic)       # time.monotonic() [s]

    def note(self, event: str, node: str | None = None, detail: str = '') -> None:
        """Record a fault event and print it."""
        entry = {'t_s': round(time.monotonic() - self.t_start, 3),
                 'monotonic_s': time.monotonic(), 'event': event, 'node': node,
                 'trial': self.current_trial, 'detail': detail}
        self.events.append(entry)
        print_fault(self.console, entry)
