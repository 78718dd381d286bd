# SPDX-License-Identifier: GPL-3.0-or-later
"""Long core work (detection, capture) on a worker thread, so the interface
stays live. The worker runs pure core code and never touches bpy; a modal
operator polls it on a timer. cancel() makes the next progress call raise
core.errors.Cancelled inside the worker."""
import threading

from ..core.errors import Cancelled


class BackgroundJob:
    def __init__(self, fn, *args, **kwargs):
        self._fn, self._args, self._kwargs = fn, args, kwargs
        self._cancel = threading.Event()
        self.done, self.total = 0, 0
        self.result, self.error = None, None
        self._thread = threading.Thread(target=self._run, daemon=True)

    def progress(self, done, total):
        if self._cancel.is_set():
            raise Cancelled("cancelled")
        self.done, self.total = done, total

    def _run(self):
        try:
            self.result = self._fn(*self._args, progress=self.progress, **self._kwargs)
        except BaseException as exc:          # handed to the main thread, which reports it
            self.error = exc

    def start(self):
        self._thread.start()
        return self

    def cancel(self):
        self._cancel.set()

    @property
    def finished(self) -> bool:
        return not self._thread.is_alive() and self._thread.ident is not None

    def wait(self, timeout=None):
        self._thread.join(timeout)
        return self

    @property
    def fraction(self) -> float:
        return self.done / self.total if self.total else 0.0
