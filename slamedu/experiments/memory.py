"""Resident memory: the peak of a block (:class:`PeakMemory`, for the benchmarks) and handing the heap's free
pages back to the system between the runs of ``compare`` (:func:`release_free_memory`).

Both read glibc's behaviour: by default it raises its mmap threshold after the first large free and then
recycles freed heap memory, so resident memory stops tracking what is in use, and a process's pages stay
resident after the buffers on them are freed. Elsewhere (macOS, musl) the calls do nothing.
"""
from __future__ import annotations

import threading
import time

from ..validation import positive_int

_PAGE_BYTES = 4096


def _rss_bytes() -> int:
    with open("/proc/self/statm") as statm:
        return int(statm.read().split()[1]) * _PAGE_BYTES


#: PeakMemory's default: glibc maps every buffer above this many bytes and unmaps it when freed.
MMAP_THRESHOLD = 64 * 1024
#: The threshold for timing runs (:func:`measure`'s ``mmap_threshold``, ``slamedu bench`` and
#: ``benchmarks/bench_linear_t.py``): glibc's own ceiling. At 64 KiB every large temporary is fresh
#: pages, one page fault each: the mean field at T = 8,000, M = 100 took 3.2 million faults and
#: 10.8 s of CPU time against 42,000 faults and 3.9 s with glibc's defaults. Above 32 MiB (the long
#: runs' V buffers and sample batches) memory is still tracked buffer by buffer; smaller freed blocks
#: are recycled and the peak can include them.
TIMING_MMAP_THRESHOLD = 32 * 1024 * 1024


def _map_large_buffers(threshold: int = MMAP_THRESHOLD) -> None:
    """Ask glibc to mmap every buffer above ``threshold`` bytes and unmap it when freed.

    By default glibc raises its mmap threshold after the first large free and
    then recycles freed heap memory, so resident memory stops tracking what
    is in use. A fixed threshold turns that off (for the rest of the process).
    Elsewhere this does nothing.
    """
    import ctypes
    import ctypes.util

    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"))
        libc.mallopt(-3, int(threshold))  # M_MMAP_THRESHOLD
        libc.mallopt(-1, 128 * 1024)  # M_TRIM_THRESHOLD
        # glibc maps a buffer only when its heap cannot hold it: blocks freed earlier (before the fixed
        # threshold) would serve a new buffer from pages already resident, and the peak would miss it.
        # malloc_trim hands those free pages back, so that every buffer is fresh pages.
        libc.malloc_trim(0)
    except (OSError, AttributeError, TypeError):
        pass


class PeakMemory:
    """Peak resident memory above the starting level while the block runs (sampled every 2 ms).

    Resident memory counts numpy and torch buffers alike, which tracemalloc
    does not; with large buffers mapped and unmapped one by one (see
    ``_map_large_buffers``) it tracks the memory in use to within a page. Each fresh page costs a
    page fault, which slows programs with many large temporaries (three times, for the mean field):
    time with ``mmap_threshold=TIMING_MMAP_THRESHOLD``.
    """

    def __init__(self, mmap_threshold: int = MMAP_THRESHOLD):
        self.mmap_threshold = positive_int("mmap_threshold", mmap_threshold)

    def __enter__(self):
        _map_large_buffers(self.mmap_threshold)
        self.baseline = self.peak = _rss_bytes()
        self.samples = 0  # how many times the sampler has read the resident memory
        self._running = True
        self._thread = threading.Thread(target=self._sample, daemon=True)
        self._thread.start()
        return self

    def _sample(self):
        while self._running:
            self.peak = max(self.peak, _rss_bytes())
            self.samples += 1
            time.sleep(0.002)

    def __exit__(self, *exc):
        self._running = False
        self._thread.join()
        self.peak = max(self.peak, _rss_bytes())

    @property
    def megabytes(self) -> float:
        return (self.peak - self.baseline) / 2**20


def release_free_memory() -> None:
    """Hand the heap's free pages back to the system (glibc's ``malloc_trim``; no garbage collection, which
    takes some 0.1 s with torch loaded and would slow a many-world study).

    ``compare`` calls it after each estimator: a run's temporaries (the variational smoothers' sample
    batches and autograd buffers, some 60 MB on MR.CLAM 6) are freed but their pages would stay resident,
    and the next estimator's buffers need not fit the holes they leave. Measured on ``slamedu compare
    --dataset mrclam6:2 --quiet`` (peak resident, three runs each): 415-423 MB with it, 420-457 MB without.
    """
    import ctypes
    import ctypes.util

    try:
        ctypes.CDLL(ctypes.util.find_library("c")).malloc_trim(0)
    except (OSError, AttributeError, TypeError):
        pass
