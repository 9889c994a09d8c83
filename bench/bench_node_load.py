"""Node load of the ROS stack on the simulator: rates, times, stale-cloud stops, CPU by node.

Starts, headless and on a private ROS master, one configuration at a time, lets the robot drive
forward for a fixed wall time and reports from the topics (prints a table, asserts nothing):

* the perception node's ``/diagnostics``: processed rate (``rate_hz``) against ``received_hz``
  (synchronized RGB-D pairs; the camera runs at 5 Hz), ``dropped_replaced``, skipped frames,
  stage times (network, map, cycle) and its own image-stamp -> publish latency;
* ``obstacle_cloud``: rate per wall second and per sim second, and the latency from the cloud's
  header stamp (= the image stamp) to the sim clock at receipt here;
* the safety controller's ``~state``: stops by reason (transitions from ``driving`` into a held
  state), the share of cycles in each state;
* CPU per node process (utime + stime from ``/proc/<pid>/stat``, threads and child processes
  included) in % of one core, so that the simulator's share of the 2 cores is visible.

Configurations (``--configs``):

* ``a``: ``demo.launch`` (greenhouse_sim + perception_node + safety_controller);
* ``b``: ``sim_navigation.launch`` (adds scan_filter + move_base) plus the safety controller of
  ``forward_motion.launch``, from a launch file written into ``--out``; move_base gets no goal, so
  it only keeps its costmaps up to date while the safety controller drives;
* ``c``: ``a`` beside 2 busy-loop processes (one per core) started after the warm-up.

``--runtime``, ``--threads`` and ``--perception-nice`` set the perception node's ``~runtime``,
``~threads`` and ``~nice``; ``--busy-nice`` runs config c's busy loops at a lower priority (a
plain ``nice`` of the robot's other work, which weighs nothing against a node in another
autogroup: see trav_nav.base.priority); the perception node's resident memory is read at the start and the end of
the measurement, and the runtime it runs from its start-up line.

``--laps`` keeps the robot driving for the whole run (a path is 7.5 m, 75 s at the safety
controller's 0.1 m/s): when it comes within 0.5 m of a path's end, or has been held for
``--lap-hold`` wall seconds, the bench carries it to the start of the next path of the house
(``/greenhouse_sim/teleport``, world frame; odom keeps its frame, so the map stays true) and counts
a lap. The perception node's resident memory is sampled every ``--rss-every`` seconds; the JSON
holds the series and its slope over the second half, and a PNG per run plots memory, processed
rate and the safety controller's state over the run.

The default run (``a`` for 20 s) keeps ``make bench`` short; without ``roslaunch`` or the package
it prints why and exits 0. The README's runs:

    source scripts/env.bash; python bench/bench_node_load.py --configs c --duration 120 --runtime aoti --tag _c_aoti
    python bench/bench_node_load.py --configs b --duration 600 --runtime aoti --tag _b_aoti_600
    python bench/bench_node_load.py --configs b --duration 900 --runtime aoti --laps --tag _b_laps
"""

import argparse
import json
import math
import os
import re
import shutil
import signal
import statistics
import struct
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {
    "a": "demo.launch (sim + perception + safety controller)",
    "b": "sim_navigation.launch (+ scan_filter + move_base) + safety controller",
    "c": "a + 2 busy-loop processes",
}
CLK_TCK = os.sysconf("SC_CLK_TCK")
MAP_STAGES = ("projection", "binning", "bayes_update", "pruning", "clouds")  # after the network
HELD = ("obstacle", "holdoff", "stale_cloud", "no_cloud", "no_tf")
#: The house the launch files start (seed 0, 3 paths of 7.5 m; the robot 0.8 m before path 0).
HOUSE_SEED, NUM_PATHS, PATH_LENGTH, START_OFFSET = 0, 3, 7.5, -0.8
LAP_END_MARGIN = 0.5  # a lap ends this far before the path's end [m] (the end wall stops the robot there)

LAUNCH = """<launch>
  <!-- written by bench/bench_node_load.py: {what} -->
  <arg name="runtime" default=""/>
  <arg name="threads" default=""/>
  <include file="$(find trav_nav)/launch/{launch}">
    <arg name="runtime" value="$(arg runtime)"/>
    <arg name="threads" value="$(arg threads)"/>
  </include>{extra}
</launch>
"""
SAFETY_NODE = """
  <node pkg="trav_nav" type="safety_controller" name="safety_controller" output="screen">
    <rosparam file="$(find trav_nav)/config/safety_controller.yaml" command="load"/>
  </node>"""
# after the include, so that it overrides config/perception.yaml's value that the node's <rosparam> loads
NICE_PARAM = """
  <param name="/perception_node/nice" value="{nice}" type="int"/>"""


# ------------------------------------------------------------------ processes and CPU
def _proc_table():
    """pid -> (ppid, utime + stime ticks) of every process."""
    table = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            with open(f"/proc/{entry}/stat") as f:
                fields = f.read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        table[int(entry)] = (int(fields[1]), int(fields[11]) + int(fields[12]))
    return table


def _cmdline(pid):
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as f:
            return [a.decode(errors="replace") for a in f.read().split(b"\0") if a]
    except OSError:
        return []


def _name(pid):
    args = _cmdline(pid)
    for a in args:
        if a.startswith("__name:="):
            return a.split(":=", 1)[1]
    for a in args[:3]:
        base = os.path.basename(a)
        if base in ("rosmaster", "roslaunch", "rosout"):
            return base
    return os.path.basename(args[1] if len(args) > 1 and "python" in args[0] else (args[0] if args else str(pid)))


def node_cpu_ticks(root_pid, extra):
    """{name: ticks} for the direct children of roslaunch (with their descendants), roslaunch
    itself and the ``extra`` {name: pid} processes (without their children)."""
    table = _proc_table()
    children = {}
    for pid, (ppid, _) in table.items():
        children.setdefault(ppid, []).append(pid)

    def subtree(pid):
        total, stack = 0, [pid]
        while stack:
            p = stack.pop()
            total += table.get(p, (0, 0))[1]
            stack.extend(children.get(p, []))
        return total

    out = {"roslaunch": table.get(root_pid, (0, 0))[1]}
    for pid in children.get(root_pid, []):
        name = _name(pid)
        out[name] = out.get(name, 0) + subtree(pid)
    for name, pid in extra.items():  # own threads only (roslaunch is a child of this script)
        out[name] = out.get(name, 0) + table.get(pid, (0, 0))[1]
    return out


# ------------------------------------------------------------------ one configuration (child process)
def _pct(values, q):
    if not values:
        return float("nan")
    s = sorted(values)
    return s[min(len(s) - 1, int(round(q / 100 * (len(s) - 1))))]


def launch_file(config, perception_nice=0):
    """The launch file of a configuration: demo.launch (a, c) or sim_navigation.launch plus the
    forward safety controller (b), and the perception node's ~nice where it is not 0."""
    extra = NICE_PARAM.format(nice=int(perception_nice)) if perception_nice else ""
    if config == "b":
        return LAUNCH.format(what="sim_navigation.launch + the forward safety controller", launch="sim_navigation.launch",
                             extra=SAFETY_NODE + extra)
    return LAUNCH.format(what="demo.launch", launch="demo.launch", extra=extra)


def run_one(config, opts, port, out_dir):
    env = dict(os.environ, ROS_MASTER_URI=f"http://127.0.0.1:{port}")
    os.environ["ROS_MASTER_URI"] = env["ROS_MASTER_URI"]
    launch = out_dir / f"config_{config}{opts.tag}.launch"
    launch.write_text(launch_file(config, opts.perception_nice))
    args = ["roslaunch", "-p", str(port), str(launch), f"runtime:={opts.runtime}", f"threads:={opts.threads}"]
    log_path = out_dir / f"roslaunch_{config}{opts.tag}.log"
    log = open(log_path, "w")
    launch_proc = subprocess.Popen(args, env=env, stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    busy = []
    try:
        import rosgraph

        master = rosgraph.Master("/bench_node_load")
        t0 = time.monotonic()
        while True:
            if launch_proc.poll() is not None:
                raise RuntimeError(f"roslaunch exited with {launch_proc.returncode}; see {log.name}")
            try:
                if master.hasParam("/use_sim_time"):
                    break
            except Exception:
                pass
            if time.monotonic() - t0 > 60:
                raise RuntimeError("no ROS master with /use_sim_time after 60 s")
            time.sleep(0.5)
        return _measure(config, opts, launch_proc, busy, log_path)
    finally:
        for p in busy:
            p.kill()
            p.wait()
        try:
            os.killpg(launch_proc.pid, signal.SIGINT)
            launch_proc.wait(timeout=20)
        except (subprocess.TimeoutExpired, ProcessLookupError):
            try:
                os.killpg(launch_proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            launch_proc.wait()
        log.close()


def _rss_mib(root_pid, name):
    """Resident memory [MiB] of the first child of ``root_pid`` named ``name`` (None if absent)."""
    for pid, (ppid, _) in _proc_table().items():
        if ppid == root_pid and _name(pid) == name:
            try:
                with open(f"/proc/{pid}/status") as f:
                    for line in f:
                        if line.startswith("VmRSS:"):
                            return round(int(line.split()[1]) / 1024.0, 1)
            except OSError:
                return None
    return None


def _effective_runtime(log_path):
    """The runtime the perception node says it runs (its start-up line in the roslaunch log)."""
    try:
        text = Path(log_path).read_text(errors="replace")
    except OSError:
        return None
    m = re.search(r"threshold [0-9.]+, (\w+) runtime\)", text)
    return m.group(1) if m else None


class LapDriver:
    """Keeps the robot driving: carries it to the start of the next path when it nears the end of
    one or has been held for ``hold_s`` wall seconds (the callbacks feed it; :meth:`tick` acts)."""

    def __init__(self, publish, hold_s, now):
        from trav_nav.sim.world import GreenhouseConfig

        house = GreenhouseConfig(seed=HOUSE_SEED, num_paths=NUM_PATHS, path_length=PATH_LENGTH)
        self.starts = [(START_OFFSET, house.path_y(i)) for i in range(NUM_PATHS)]
        self.publish, self.hold_s = publish, float(hold_s)
        self.path, self.laps = 0, []
        self.pose = None
        self.driven_m = 0.0
        self.held_since = None
        self.settle_until = now + 2.0
        self.lap_start = now

    def on_pose(self, x, y):
        if self.pose is not None:
            step = math.hypot(x - self.pose[0], y - self.pose[1])
            if step < 0.5:  # a teleport is no drive
                self.driven_m += step
        self.pose = (x, y)

    def on_state(self, state, now):
        if state == "driving":
            self.held_since = None
        elif self.held_since is None:
            self.held_since = now

    def tick(self, now, t0):
        if self.pose is None or now < self.settle_until:
            return
        x, y = self.pose
        reason = None
        if x >= PATH_LENGTH - LAP_END_MARGIN:
            reason = "end"
        elif self.held_since is not None and now - self.held_since >= self.hold_s:
            reason = "held"
        if reason is None:
            return
        self.laps.append({"t_s": round(now - t0, 1), "path": self.path, "x_reached_m": round(x, 2), "reason": reason,
                          "lap_s": round(now - self.lap_start, 1)})
        self.path = (self.path + 1) % len(self.starts)
        self.publish(*self.starts[self.path])
        self.held_since = None
        self.settle_until = now + 2.0
        self.lap_start = now


def _slope_per_min(series):
    """Least-squares slope [MiB/min] of (t_s, MiB) samples (None with fewer than 3)."""
    pts = [(t, v) for t, v in series if v is not None]
    if len(pts) < 3:
        return None
    n = len(pts)
    mt, mv = sum(t for t, _ in pts) / n, sum(v for _, v in pts) / n
    den = sum((t - mt) ** 2 for t, _ in pts)
    return round(60.0 * sum((t - mt) * (v - mv) for t, v in pts) / den, 3) if den > 0 else None


def _measure(config, opts, launch_proc, busy, log_path):
    duration, warmup_timeout = opts.duration, opts.warmup_timeout
    import rospy
    from diagnostic_msgs.msg import DiagnosticArray
    from std_msgs.msg import String

    rospy.init_node("bench_node_load", anonymous=True, disable_signals=True)
    lock = threading.Lock()
    rec = {"on": False, "clouds": [], "diag": [], "diag_wall": [], "states": [], "state_wall": [], "first_cloud": None}
    laps = None

    def on_cloud(msg):
        now = rospy.get_rostime().to_sec()
        wall = time.monotonic()
        _seq, secs, nsecs = struct.unpack_from("<III", msg._buff, 0)
        with lock:
            if rec["first_cloud"] is None:
                rec["first_cloud"] = wall
            if rec["on"]:
                rec["clouds"].append((wall, now, secs + 1e-9 * nsecs))

    def on_diag(msg):
        for st in msg.status:
            if "perception" in st.name:
                with lock:
                    if rec["on"]:
                        rec["diag"].append({kv.key: kv.value for kv in st.values})
                        rec["diag_wall"].append(time.monotonic())

    def on_state(msg):
        state = json.loads(msg.data)["state"]
        with lock:
            if rec["on"]:
                rec["states"].append(state)
                rec["state_wall"].append(time.monotonic())
            if laps is not None:
                laps.on_state(state, time.monotonic())

    def on_truth(msg):
        with lock:
            if laps is not None:
                laps.on_pose(msg.pose.pose.position.x, msg.pose.pose.position.y)

    rospy.Subscriber("/obstacle_cloud", rospy.AnyMsg, on_cloud, queue_size=20)
    rospy.Subscriber("/diagnostics", DiagnosticArray, on_diag, queue_size=20)
    rospy.Subscriber("/safety_controller/state", String, on_state, queue_size=200)
    if opts.laps:
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import Odometry

        teleport = rospy.Publisher("/greenhouse_sim/teleport", PoseStamped, queue_size=1)

        def carry(x, y):
            msg = PoseStamped()
            msg.header.frame_id = "world"
            msg.pose.position.x, msg.pose.position.y = x, y
            msg.pose.orientation.w = 1.0  # paths run along +x
            teleport.publish(msg)

        rospy.Subscriber("/ground_truth/odom", Odometry, on_truth, queue_size=5)
    t0 = time.monotonic()
    while rec["first_cloud"] is None:
        if launch_proc.poll() is not None:
            raise RuntimeError(f"roslaunch exited with {launch_proc.returncode} before the first obstacle_cloud")
        if time.monotonic() - t0 > warmup_timeout:
            raise RuntimeError(f"no obstacle_cloud within {warmup_timeout:.0f} s")
        time.sleep(0.2)
    warmup = time.monotonic() - t0
    time.sleep(3.0)  # let the first frames' start-up cost pass
    extra = {}
    if config == "c":
        for i in range(2):
            p = subprocess.Popen([sys.executable, "-c", f"import os; os.nice({opts.busy_nice})\nwhile True: pass"],
                                 start_new_session=True)
            busy.append(p)
            extra[f"busy_loop_{i}"] = p.pid
    extra["bench (this script)"] = os.getpid()
    ticks0 = node_cpu_ticks(launch_proc.pid, extra)
    rss0 = _rss_mib(launch_proc.pid, "perception_node")
    load0 = os.getloadavg()
    wall0, sim0 = time.monotonic(), rospy.get_rostime().to_sec()
    rss_series = [(0.0, rss0)]
    with lock:
        if opts.laps:
            laps = LapDriver(carry, opts.lap_hold, wall0)
        rec["on"] = True
    next_rss = wall0 + opts.rss_every
    while True:
        now = time.monotonic()
        if now - wall0 >= duration:
            break
        if now >= next_rss:
            rss_series.append((round(now - wall0, 1), _rss_mib(launch_proc.pid, "perception_node")))
            next_rss += opts.rss_every
        if laps is not None:
            with lock:
                laps.tick(now, wall0)
        if launch_proc.poll() is not None:
            break
        time.sleep(min(0.25, max(0.0, wall0 + duration - now)))
    with lock:
        rec["on"] = False
    wall1, sim1 = time.monotonic(), rospy.get_rostime().to_sec()
    ticks1 = node_cpu_ticks(launch_proc.pid, extra)
    rss1 = _rss_mib(launch_proc.pid, "perception_node")
    rss_series.append((round(wall1 - wall0, 1), rss1))
    load1 = os.getloadavg()
    if launch_proc.poll() is not None:
        raise RuntimeError(f"roslaunch exited with {launch_proc.returncode} during the measurement")
    wall, sim = wall1 - wall0, sim1 - sim0
    cpu = {n: 100.0 * (ticks1.get(n, 0) - ticks0.get(n, 0)) / CLK_TCK / wall for n in ticks1}
    cpu = {n: round(v, 1) for n, v in sorted(cpu.items(), key=lambda kv: -kv[1]) if v >= 0.05}

    def diag_values(key):
        out = []
        for d in rec["diag"]:
            try:
                v = float(d[key])
            except (KeyError, ValueError):
                continue
            if v == v:
                out.append(v)
        return out

    times = {}
    for key in sorted({k for d in rec["diag"] for k in d if k.startswith("time_")}):
        v = diag_values(key)
        times[key[len("time_"):-len("_ms")]] = round(statistics.mean(v), 2) if v else None
    map_stages = [times.get(k) for k in MAP_STAGES if times.get(k) is not None]
    times["map"] = round(sum(map_stages), 2) if map_stages else None
    skipped = Counter()
    for d in rec["diag"]:
        for k, v in d.items():
            if k.startswith("skipped_"):
                skipped[k[len("skipped_"):]] += int(v)
    latency = [1e3 * (now - stamp) for _, now, stamp in rec["clouds"]]
    states = rec["states"]
    stops = Counter()
    for prev, cur in zip(states, states[1:]):
        if prev == "driving" and cur in HELD:
            stops[cur] += 1
    stale_events = sum(1 for prev, cur in zip(states, states[1:]) if cur == "stale_cloud" and prev != "stale_cloud")
    share = {s: round(100.0 * n / len(states), 1) for s, n in Counter(states).most_common()} if states else {}
    rate = diag_values("rate_hz")
    received = diag_values("received_hz")
    result = {
        "config": config,
        "description": CONFIGS[config],
        "runtime": opts.runtime or "config/perception.yaml's",
        "threads": opts.threads or "config/perception.yaml's",
        "busy_nice": opts.busy_nice if config == "c" else None,
        "perception_nice": opts.perception_nice,
        "runtime_effective": _effective_runtime(log_path),
        "date": time.strftime("%Y-%m-%d"),
        "wall_s": round(wall, 1),
        "sim_s": round(sim, 1),
        "real_time_factor": round(sim / wall, 3),
        "warmup_wall_s": round(warmup, 1),
        "loadavg_before": [round(x, 2) for x in load0],
        "loadavg_after": [round(x, 2) for x in load1],
        "cpu_count": os.cpu_count(),
        "perception": {
            "diagnostics_messages": len(rec["diag"]),
            "rate_hz_mean": round(statistics.mean(rate), 2) if rate else None,
            "received_hz_mean": round(statistics.mean(received), 2) if received else None,
            "dropped_replaced": int(sum(diag_values("dropped_replaced"))),
            "skipped": dict(skipped),
            "latency_ms_mean": round(statistics.mean(diag_values("latency_ms")), 1) if diag_values("latency_ms") else None,
            "latency_max_ms": round(max(diag_values("latency_max_ms")), 1) if diag_values("latency_max_ms") else None,
            "times_ms_mean": times,
            "rss_mib_start_end": [rss0, rss1],
            "rss_mib_max": max((v for _, v in rss_series if v is not None), default=None),
            "rss_series_s_mib": rss_series,
            "rss_slope_mib_per_min_second_half": _slope_per_min([(t, v) for t, v in rss_series if t >= wall / 2]),
        },
        "obstacle_cloud": {
            "count": len(rec["clouds"]),
            "hz_wall": round(len(rec["clouds"]) / wall, 2),
            "hz_sim": round(len(rec["clouds"]) / sim, 2) if sim > 0 else None,
            "stamp_to_receipt_sim_ms": {
                "p50": round(_pct(latency, 50), 1),
                "p90": round(_pct(latency, 90), 1),
                "max": round(max(latency), 1) if latency else None,
            },
        },
        "safety_controller": {
            "cycles": len(states),
            "stops": dict(stops),
            "stale_cloud_stops_per_wall_min": round(60.0 * stops["stale_cloud"] / wall, 2),
            "stale_cloud_stops_per_sim_min": round(60.0 * stops["stale_cloud"] / sim, 2) if sim > 0 else None,
            "stale_cloud_events": stale_events,  # entries into stale_cloud from any state (also while stopped)
            "state_share_pct": share,
        },
        "cpu_pct_of_one_core": cpu,
        "laps": None if laps is None else {
            "count": len(laps.laps), "ended_at_path_end": sum(1 for lap in laps.laps if lap["reason"] == "end"),
            "held_for_lap_hold": sum(1 for lap in laps.laps if lap["reason"] == "held"), "lap_hold_s": opts.lap_hold,
            "driven_m": round(laps.driven_m, 1), "list": laps.laps},
        "timeline": {"diag_t_s": [round(t - wall0, 2) for t in rec["diag_wall"]], "rate_hz": [d.get("rate_hz") for d in rec["diag"]],
                     "state_t_s": [round(t - wall0, 2) for t in rec["state_wall"]], "state": states},
    }
    rospy.signal_shutdown("done")
    return result


def format_table(r):
    p, c, s = r["perception"], r["obstacle_cloud"], r["safety_controller"]
    t = p["times_ms_mean"]
    lat = c["stamp_to_receipt_sim_ms"]

    def ms(key):
        return "n/a" if t.get(key) is None else f"{t[key]:.1f}"

    lines = [
        f"config {r['config']}: {r['description']}; runtime {r.get('runtime_effective')} (asked: {r.get('runtime')}), "
        f"threads {r.get('threads')}, perception nice {r.get('perception_nice')}"
        + (f", busy loops at nice {r['busy_nice']}" if r.get("busy_nice") is not None else ""),
        f"  {r['wall_s']:.0f} s wall = {r['sim_s']:.1f} s sim (factor {r['real_time_factor']:.2f}), "
        f"{r['cpu_count']} CPUs, load {r['loadavg_before'][0]:.2f} -> {r['loadavg_after'][0]:.2f}",
        f"  perception   rate {p['rate_hz_mean']} Hz of {p['received_hz_mean']} Hz received (camera 5 Hz sim), "
        f"dropped_replaced {p['dropped_replaced']}, skipped {p['skipped'] or 0}",
        f"               network {ms('network')} ms, map {ms('map')} ms, RSS {p.get('rss_mib_start_end')} MiB (start, end), "
        f"cycle {ms('cycle')} ms (means of the 1 s diagnostics); own latency {p['latency_ms_mean']} ms mean, {p['latency_max_ms']} ms max",
        f"  obstacle_cloud {c['count']} clouds: {c['hz_wall']:.2f} Hz wall, {c['hz_sim']:.2f} Hz sim; "
        f"stamp -> receipt (sim) p50 {lat['p50']:.0f} ms, p90 {lat['p90']:.0f} ms, max {lat['max']} ms",
        f"  safety       stops {s['stops'] or 0}; stale_cloud {s['stale_cloud_stops_per_wall_min']:.2f}/wall min, "
        f"{s['stale_cloud_stops_per_sim_min']:.2f}/sim min; entries into stale_cloud from any state {s.get('stale_cloud_events')}; "
        f"cycles {s['cycles']}, state share % {s['state_share_pct']}",
        f"  memory       perception RSS max {p.get('rss_mib_max')} MiB, slope over the second half "
        f"{p.get('rss_slope_mib_per_min_second_half')} MiB/min ({len(p.get('rss_series_s_mib') or [])} samples)",
        "  CPU % of one core: " + ", ".join(f"{n} {v:.1f}" for n, v in r["cpu_pct_of_one_core"].items()),
        f"  stage times ms: {t}",
    ]
    laps = r.get("laps")
    if laps:
        lines.insert(-2, f"  laps         {laps['count']} ({laps['ended_at_path_end']} to a path's end, {laps['held_for_lap_hold']} "
                         f"carried on after {laps['lap_hold_s']:g} s held), {laps['driven_m']} m driven")
    return "\n".join(lines)


def plot_run(r, path):
    """Memory, processed rate and the safety controller's state over one run (PNG); False without matplotlib."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return False
    fig, axes = plt.subplots(3, 1, figsize=(9, 7), sharex=True, gridspec_kw={"height_ratios": [2, 2, 1]})
    rss = [(t / 60, v) for t, v in r["perception"]["rss_series_s_mib"] if v is not None]
    axes[0].plot([t for t, _ in rss], [v for _, v in rss], "-o", ms=2)
    axes[0].set_ylabel("perception RSS [MiB]")
    tl = r["timeline"]
    rate = [(t / 60, float(v)) for t, v in zip(tl["diag_t_s"], tl["rate_hz"]) if v not in (None, "nan")]
    axes[1].plot([t for t, _ in rate], [v for _, v in rate], lw=0.8)
    axes[1].axhline(5.0, color="grey", ls="--", lw=0.8)
    axes[1].set_ylabel("processed [Hz]")
    axes[1].set_ylim(0, 6)
    names = ["driving"] + list(HELD)
    level = {n: i for i, n in enumerate(names)}
    axes[2].plot([t / 60 for t in tl["state_t_s"]], [level.get(st, len(names)) for st in tl["state"]], drawstyle="steps-post", lw=0.8)
    axes[2].set_yticks(range(len(names)))
    axes[2].set_yticklabels(names, fontsize=7)
    axes[2].set_ylabel("safety state")
    for lap in (r.get("laps") or {}).get("list", []):
        for ax in axes:
            ax.axvline(lap["t_s"] / 60, color="green" if lap["reason"] == "end" else "orange", lw=0.6, alpha=0.6)
    axes[2].set_xlabel("wall minutes (vertical lines: laps, green to a path's end, orange carried on after a hold)")
    p = r["perception"]
    fig.suptitle(f"config {r['config']}, {r.get('runtime_effective')}, {r['date']}: "
                 f"{p['rate_hz_mean']} Hz, {r['safety_controller']['stops'].get('stale_cloud', 0)} stale-cloud stops, "
                 f"RSS {p['rss_mib_start_end'][0]} -> {p['rss_mib_start_end'][1]} MiB", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return True


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--configs", default="a", help="comma-separated subset of a,b,c (default a)")
    ap.add_argument("--duration", type=float, default=20.0, help="measured wall seconds per configuration (default 20)")
    ap.add_argument("--warmup-timeout", type=float, default=180.0, help="wall seconds to wait for the first obstacle_cloud")
    ap.add_argument("--runtime", default="", help="the perception node's ~runtime (auto, eager, aoti; default: the config's)")
    ap.add_argument("--threads", default="", help="the perception node's ~threads (default: the config's)")
    ap.add_argument("--busy-nice", type=int, default=0, help="nice value of config c's busy loops (default 0, as the nodes)")
    ap.add_argument("--perception-nice", type=int, default=0, help="the perception node's ~nice (default 0: as started)")
    ap.add_argument("--laps", action="store_true", help="keep the robot driving: carry it to the next path's start at a path's end "
                    "or after --lap-hold s held")
    ap.add_argument("--lap-hold", type=float, default=20.0, help="--laps: wall seconds held before the robot is carried on (default 20)")
    ap.add_argument("--rss-every", type=float, default=10.0, help="sample the perception node's memory every this many s (default 10)")
    ap.add_argument("--tag", default="", help="suffix of the output files, to keep several runs apart")
    ap.add_argument("--port", type=int, default=11511, help="private ROS master port")
    ap.add_argument("--out", default="out/bench_node_load", help="folder for the JSON and the roslaunch logs")
    ap.add_argument("--run-one", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    out_dir = Path(args.out)
    out_dir.mkdir(parents=True, exist_ok=True)
    if args.run_one:
        result = run_one(args.run_one, args, args.port, out_dir)
        (out_dir / f"config_{args.run_one}{args.tag}.json").write_text(json.dumps(result, indent=2))
        return 0
    if shutil.which("roslaunch") is None:
        print("bench_node_load: skipped: no roslaunch on PATH (source the catkin workspace's setup.bash)")
        return 0
    try:
        subprocess.run(["rospack", "find", "trav_nav"], check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError):
        print("bench_node_load: skipped: rospack cannot find package trav_nav (source the workspace)")
        return 0
    results = []
    for config in [c.strip() for c in args.configs.split(",") if c.strip()]:
        if config not in CONFIGS:
            ap.error(f"unknown config {config!r}")
        cmd = [sys.executable, __file__, "--run-one", config, "--duration", str(args.duration),
               "--warmup-timeout", str(args.warmup_timeout), "--port", str(args.port), "--out", str(out_dir),
               "--runtime", args.runtime, "--threads", str(args.threads), "--busy-nice", str(args.busy_nice),
               "--perception-nice", str(args.perception_nice), "--lap-hold", str(args.lap_hold), "--rss-every", str(args.rss_every),
               "--tag", args.tag] + (["--laps"] if args.laps else [])
        rc = subprocess.run(cmd).returncode
        path = out_dir / f"config_{config}{args.tag}.json"
        if rc != 0 or not path.exists():
            print(f"bench_node_load: config {config} failed (exit {rc}); see {out_dir}/roslaunch_{config}{args.tag}.log")
            continue
        result = json.loads(path.read_text())
        results.append(result)
        print(format_table(result), flush=True)
        png = out_dir / f"config_{config}{args.tag}.png"
        if plot_run(result, png):
            print(f"  plot: {png}", flush=True)
    (out_dir / f"results{args.tag}.json").write_text(json.dumps(results, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
