"""Peak resident memory of a block of code or of the whole process.

Peak resident set size (RSS) of this process during a block: Linux's high-water mark is
reset (``/proc/self/clear_refs`` = 5) before the block and ``VmHWM`` read after; reported
with the increase over the RSS at the start. Where that is not available, the
``resource.getrusage`` ``ru_maxrss`` delta (which only grows when the block exceeds the
process's earlier peak). ``memory_method`` in the result says which.
"""

import re
import sys

__all__ = ["MemoryProbe", "status_kb", "maxrss_kb"]


def status_kb(key):
    """The ``key`` line of ``/proc/self/status`` in kB (None where there is none)."""
    try:
        with open("/proc/self/status") as f:
            m = re.search(rf"^{key}:\s+(\d+)\s+kB", f.read(), re.M)
        return int(m.group(1)) if m else None
    except OSError:
        return None


def _reset_peak() -> bool:
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
        return True
    except OSError:
        return False


def maxrss_kb():
    """The process's peak RSS so far [kB] from ``getrusage`` (macOS reports bytes)."""
    import resource

    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r // 1024 if sys.platform == "darwin" else r


class MemoryProbe:
    """``with MemoryProbe() as mem: ...``; then ``mem.result`` holds ``memory_method``,
    ``peak_rss_mb`` and ``peak_rss_increase_mb`` [MB = 2^20 bytes] of the block."""

    def __enter__(self):
        self.rss0 = status_kb("VmRSS")
        self.hwm = _reset_peak() and self.rss0 is not None
        self.maxrss0 = maxrss_kb()
        return self

    def __exit__(self, *exc):
        if self.hwm:
            peak = status_kb("VmHWM")
            self.result = {"memory_method": "VmHWM after /proc/self/clear_refs reset",
                           "peak_rss_mb": peak / 1024.0,
                           "peak_rss_increase_mb": (peak - self.rss0) / 1024.0}
        else:
            self.result = {"memory_method": "resource.getrusage ru_maxrss delta",
                           "peak_rss_mb": maxrss_kb() / 1024.0,
                           "peak_rss_increase_mb": (maxrss_kb() - self.maxrss0) / 1024.0}
        return False
