"""CPU priority of this process, for a node that must keep its rate when the cores are busy.

Linux shares the CPU between *autogroups* before it looks at a process's nice value: with
``/proc/sys/kernel/sched_autogroup_enabled`` = 1 (Ubuntu's and Debian's default) every session
is one group, and roslaunch starts each node in a session of its own (``os.setsid``), so a
node's plain nice value only weighs against its own threads. What decides its share against
the other nodes and processes is its autogroup's nice (``/proc/<pid>/autogroup``). Where
autogroups are off, the per-thread nice values decide.

:func:`set_priority` sets both: the autogroup's nice where the file exists and every existing
thread's nice (threads started later inherit it). A higher priority (a nice below the current
one, e.g. any negative one) needs CAP_SYS_NICE or an RLIMIT_NICE that allows it
(``/etc/security/limits.conf``: ``<user> - nice -10``); a lower one is always allowed.
"""

import os
from pathlib import Path
from typing import List, Optional

AUTOGROUP = Path("/proc/self/autogroup")
#: The nice values Linux accepts: highest and lowest priority.
MIN_NICE, MAX_NICE = -20, 19


def _threads() -> List[int]:
    try:
        return [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return [0]  # no procfs: the calling thread only


def autogroup_nice() -> Optional[int]:
    """This process's autogroup nice, or None where autogroups are off or unreadable."""
    try:
        text = AUTOGROUP.read_text()
    except OSError:
        return None
    parts = text.split()
    return int(parts[-1]) if len(parts) >= 3 and parts[-2] == "nice" else None


def set_priority(nice: int) -> str:
    """Give this process the nice value ``nice`` (-20 = highest .. 19 = lowest): its autogroup's
    where autogroups are on, and every thread's. Returns one sentence saying what was set.

    Raises:
        ValueError: ``nice`` outside -20..19.
        PermissionError: a ``nice`` below the current one without CAP_SYS_NICE or an
            RLIMIT_NICE that allows it; the message says how to allow it. Nothing was changed.
    """
    nice = int(nice)
    if not MIN_NICE <= nice <= MAX_NICE:
        raise ValueError(f"nice must be in {MIN_NICE}..{MAX_NICE}, got {nice}")
    before = autogroup_nice()
    try:
        if before is not None:
            AUTOGROUP.write_text(str(nice))
        for tid in _threads():
            os.setpriority(os.PRIO_PROCESS, tid, nice)
    except PermissionError as e:
        if before is not None:
            try:
                AUTOGROUP.write_text(str(before))
            except OSError:
                pass
        raise PermissionError(
            f"cannot set nice {nice} ({e.strerror}): raising the priority needs CAP_SYS_NICE or a nice limit, "
            f"e.g. '<user> - nice {nice}' in /etc/security/limits.conf (then log in again)") from e
    where = "its autogroup and every thread" if before is not None else "every thread (autogroups are off)"
    return f"nice {nice} set on {where}"
