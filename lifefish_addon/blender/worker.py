"""The worker base of the add-on's long jobs (bake, fit): pure numpy work in a thread.

A job's ``run`` touches no bpy data, so it can run in a worker thread while a modal
operator keeps the interface alive, or in the caller's thread (``start(threaded=False)``:
scripts, the command line, tests). ``cancel`` is seen by the job's progress callback,
which then returns False and the numpy core stops (``SimCancelled``).
"""

from __future__ import annotations

import threading
from abc import ABC, abstractmethod


class Worker(ABC):
    """Start, cancel and wait for one job's ``run`` (in a thread or synchronously)."""

    name = "LifeFish job"

    def __init__(self) -> None:
        self._cancel = threading.Event()
        self._thread: threading.Thread | None = None

    @abstractmethod
    def run(self) -> None:
        """The job's work (no bpy data); errors are kept for the main thread."""

    def start(self, threaded: bool = True) -> None:
        if not threaded:
            self.run()
            return
        self._thread = threading.Thread(target=self.run, name=self.name, daemon=True)
        self._thread.start()

    def cancel(self) -> None:
        self._cancel.set()

    @property
    def cancelled(self) -> bool:
        return self._cancel.is_set()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def wait(self, timeout: float | None = None) -> None:
        if self._thread is not None:
            self._thread.join(timeout)
