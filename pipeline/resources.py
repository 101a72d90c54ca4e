"""Memory estimates checked before a large allocation, so that an oversized request (a
population of 1e9, a 20,000 s simulation) is refused in one line instead of failing, or
swapping, half way through.

The estimates are rough upper bounds of what a command keeps in memory at once; the check
refuses a request only when it exceeds the memory the system reports as available.
"""

from __future__ import annotations

import os

from .errors import UserError

# A logged simulation keeps about this many bytes per sample (twmr_core.results: its log
# array, ~45 float64 columns); a DataFrame of it for --out or a table doubles that.
LOG_BYTES_PER_SAMPLE = 360
GIB = 2.0 ** 30


def available_memory() -> float | None:
    """Bytes of memory available to a new allocation (Linux: MemAvailable), or None when the
    system does not say."""
    try:
        with open("/proc/meminfo", encoding="ascii") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (OSError, ValueError, AttributeError):
        return None


def check_memory(need: float, what: str, hint: str) -> None:
    """Refuse ``what`` when its estimated ``need`` [bytes] exceeds the available memory.

    Raises
    ------
    UserError — e.g. "ga.population = 1000000000 needs about 82 GiB of memory, more than the
        21.5 GiB available: lower ga.population"
    """
    have = available_memory()
    if have is not None and need > have:
        gib = f"{need / GIB:,.0f}" if need > 100 * GIB else f"{need / GIB:.3g}"
        raise UserError(f"{what} needs about {gib} GiB of memory, more than the "
                        f"{have / GIB:.3g} GiB available: {hint}")
