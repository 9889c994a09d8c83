"""trav_nav.base.priority: the process's autogroup and thread nice values, and clear refusals."""

import os
import subprocess
import sys
import textwrap

import pytest

from trav_nav.base.priority import autogroup_nice, set_priority


def _in_child(code: str) -> str:
    """Run ``code`` in a fresh session (as roslaunch starts a node: its own autogroup)."""
    res = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True, timeout=60,
                         start_new_session=True, check=False)
    assert res.returncode == 0, res.stderr
    return res.stdout.strip()


def test_lower_priority_is_set_on_the_autogroup_and_every_thread_and_inherited():
    out = _in_child("""
        import os, threading
        from trav_nav.base.priority import autogroup_nice, set_priority
        before = threading.Thread(target=threading.Event().wait, daemon=True)
        before.start()
        msg = set_priority(7)
        nices = {int(open(f"/proc/self/task/{t}/stat").read().rsplit(")", 1)[1].split()[16]) for t in os.listdir("/proc/self/task")}
        seen = []
        later = threading.Thread(target=lambda: seen.append(os.getpriority(os.PRIO_PROCESS, 0)))
        later.start(); later.join()
        print(msg, "|", autogroup_nice(), "|", sorted(nices), "|", seen[0])
    """)
    msg, group, nices, later = (part.strip() for part in out.split("|"))
    assert msg.startswith("nice 7 set on")
    assert nices == "[7]" and later == "7"  # threads before and after the call
    if os.path.exists("/proc/self/autogroup"):
        assert group == "7" and "autogroup" in msg


def test_out_of_range_is_refused():
    with pytest.raises(ValueError, match=r"nice must be in -20..19, got 25"):
        set_priority(25)


def test_higher_priority_without_privilege_is_refused_with_the_remedy_and_changes_nothing():
    out = _in_child("""
        import os
        from trav_nav.base.priority import autogroup_nice, set_priority
        set_priority(3)              # lower first: going back below it needs the privilege
        if os.geteuid() == 0:
            os.setuid(65534)         # root: drop to nobody, who has neither CAP_SYS_NICE nor a nice limit
        try:
            set_priority(-5)
        except PermissionError as e:
            print("refused", "|", e, "|", autogroup_nice(), "|", os.getpriority(os.PRIO_PROCESS, 0))
        else:
            print("allowed", "|", "", "|", autogroup_nice(), "|", os.getpriority(os.PRIO_PROCESS, 0))
    """)
    verdict, message, group, nice = (part.strip() for part in out.split("|"))
    if verdict == "allowed":
        pytest.skip("this user may raise its priority (a nice limit in limits.conf)")
    assert "CAP_SYS_NICE" in message and "limits.conf" in message
    assert nice == "3" and group in ("3", "None")


def test_autogroup_nice_reads_this_process():
    value = autogroup_nice()
    assert value is None or -20 <= value <= 19
