"""Training batches made one or two steps ahead, in a thread of the training process.

With ``data.num_workers: 0`` (the recipes' setting on two cores: a worker
process takes one of the cores the convolutions use) the next batch used to
be made only after the step before it had finished. :class:`PrefetchLoader`
is a ``DataLoader`` whose iterator makes its batches in a background thread,
at most ``depth`` ahead of the step that reads them: the view's torch work
(the warp, min-max) releases the GIL, so it runs in the gaps the step's
narrow layers leave on the cores. The batches, their order and their values
are those of the plain loader; an error in making one is raised in the
training loop, where the plain loader would have raised it; a consumer that
stops early (a limited or interrupted epoch) stops the thread.
"""

from __future__ import annotations

import queue
import threading

from torch.utils.data import DataLoader

_DONE = object()


class _Failed:
    """An exception raised while making a batch, carried to the consumer."""

    def __init__(self, exc: BaseException):
        self.exc = exc


def _produce(source, out: queue.Queue, stop: threading.Event) -> None:
    """The thread's loop: ``source``'s batches into ``out`` until it ends, fails or ``stop`` is set. It holds no
    reference to its :class:`PrefetchIterator`, so an iterator the consumer drops is collected and stops it."""
    def put(item) -> bool:
        while not stop.is_set():
            try:
                out.put(item, timeout=0.1)
                return True
            except queue.Full:
                continue
        return False

    try:
        for batch in source:
            if not put(batch):
                return
    except BaseException as exc:      # noqa: BLE001 - re-raised in the consumer's thread
        put(_Failed(exc))
        return
    put(_DONE)


class PrefetchIterator:
    """The batches of ``source`` (an iterator), made in a daemon thread at most ``depth`` ahead."""

    def __init__(self, source, depth: int = 2):
        if depth < 1:
            raise ValueError(f"prefetch depth must be >= 1, got {depth}")
        self._queue: queue.Queue = queue.Queue(maxsize=depth)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=_produce, args=(source, self._queue, self._stop),
                                        name="rectgrasp-prefetch", daemon=True)
        self._thread.start()

    def __iter__(self):
        return self

    def __next__(self):
        if self._stop.is_set():
            raise StopIteration
        item = self._queue.get()
        if item is _DONE:
            self.close()
            raise StopIteration
        if isinstance(item, _Failed):
            self.close()
            raise item.exc
        return item

    def close(self) -> None:
        """Stop the thread (it finishes the batch it is making) and drop what it had made."""
        self._stop.set()
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                break
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)

    @property
    def alive(self) -> bool:
        return self._thread.is_alive()

    def __del__(self):
        stop = getattr(self, "_stop", None)        # None where __init__ refused its arguments
        if stop is not None:
            stop.set()


class PrefetchLoader(DataLoader):
    """A ``DataLoader`` whose batches are made ``prefetch`` steps ahead in a thread (module docstring).
    Everything else (its sampler, length, workers) is the ``DataLoader``'s; ``prefetch=0`` is the plain
    loader."""

    def __init__(self, *args, prefetch: int = 2, **kwargs):
        super().__init__(*args, **kwargs)
        self.prefetch = int(prefetch)

    def __iter__(self):
        it = super().__iter__()
        return PrefetchIterator(it, self.prefetch) if self.prefetch > 0 else it
