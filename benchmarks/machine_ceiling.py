"""What two processes at once get from this machine when they share nothing.

    python benchmarks/machine_ceiling.py [--pairs 3] [--iterations 6000000]

A fixed pure-Python compute loop (no memory traffic to speak of, no I/O, no imports) runs in a
forked child alone, and as two forked children at once, alternately in ABBA order (alone, two,
two, alone, ...) so that slow drift cancels. Per pair of readings:

- ``speedup_2``: the work of two children done at once against one child alone, in wall time
  (``2 * wall_alone / wall_two``): the 2-worker speed-up this VM gives to work that shares
  nothing, the ceiling of any sweep's;
- ``cpu_ratio``: the two children's mean CPU time against the lone child's (1 when two busy
  cores run as fast as one).

Context only: the sweeps' speed-ups in ``run_all.py`` are measured, never corrected by it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

ITERATIONS = 6_000_000  # ~0.9 s of CPU on the development machine


def spin(n: int) -> int:
    """The fixed workload: ``n`` steps of a linear congruential generator in plain Python."""
    x = 0
    for i in range(n):
        x = (x * 1103515245 + 12345 + i) & 0x7FFFFFFF
    return x


def _children(k: int, n: int) -> tuple[float, list[float]]:
    """Fork ``k`` children that each run ``spin(n)`` at once: (wall [s] until all are done,
    each child's CPU [s], from its rusage)."""
    w0 = time.perf_counter()
    pids = []
    for _ in range(k):
        pid = os.fork()
        if pid == 0:  # the child: the workload and nothing else
            try:
                spin(n)
            finally:
                os._exit(0)
        pids.append(pid)
    cpus = []
    for pid in pids:
        _, status, ru = os.wait4(pid, 0)
        if status != 0:
            raise RuntimeError(f"calibration child {pid} failed (status {status})")
        cpus.append(ru.ru_utime + ru.ru_stime)
    return time.perf_counter() - w0, cpus


def measure(pairs: int = 3, iterations: int = ITERATIONS) -> dict:
    """``pairs`` pairs of readings (one child alone, two at once) in ABBA order; per pair the
    speed-up and CPU ratio, and their medians."""
    readings = []
    load_before = [round(x, 2) for x in os.getloadavg()]
    for i in range(pairs):
        got = {}
        for k in (1, 2) if i % 2 == 0 else (2, 1):
            got[k] = _children(k, iterations)
        (w1, c1), (w2, c2) = got[1], got[2]
        readings.append(
            {
                "alone_wall_s": w1,
                "alone_cpu_s": c1[0],
                "two_wall_s": w2,
                "two_cpu_s": c2,
                "speedup_2": 2 * w1 / w2,
                "cpu_ratio": statistics.mean(c2) / c1[0],
            }
        )
    return {
        "iterations": iterations,
        "pairs": pairs,
        "load_before": load_before,
        "load_after": [round(x, 2) for x in os.getloadavg()],
        "readings": readings,
        "speedup_2_median": statistics.median(r["speedup_2"] for r in readings),
        "cpu_ratio_median": statistics.median(r["cpu_ratio"] for r in readings),
    }


def _cpu_model() -> str:
    """The processor's name as Linux reports it (``/proc/cpuinfo``), else ``platform``'s."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def render_ms(frames: int = 30) -> float:
    """The median wall time [ms] of pybullet's tiny renderer drawing an empty 320 x 240 frame
    (``frames`` readings): work that scales with the pixels and the memory behind them, which
    a busy host slows far more than it slows ``spin``."""
    import pybullet as p

    cid = p.connect(p.DIRECT)
    try:
        view = p.computeViewMatrix([0, 0, 1], [1, 0, 1], [0, 0, 1], physicsClientId=cid)
        proj = p.computeProjectionMatrixFOV(60, 4 / 3, 0.1, 20, physicsClientId=cid)
        times = []
        for _ in range(frames):
            t0 = time.perf_counter()
            p.getCameraImage(
                320,
                240,
                viewMatrix=view,
                projectionMatrix=proj,
                renderer=p.ER_TINY_RENDERER,
                physicsClientId=cid,
            )
            times.append(1000 * (time.perf_counter() - t0))
    finally:
        p.disconnect(physicsClientId=cid)
    return statistics.median(times)


def stamp(iterations: int = ITERATIONS) -> dict:
    """Which machine a benchmark ran on, and how fast it was then: the date, the CPUs, the
    platform, ``spin(iterations)``'s CPU time in a forked child alone (one reading) and an
    empty frame of the renderer (:func:`render_ms`); lower is a faster machine for both.
    Benchmarks run on their own (``startup.py``, ``image_study.py``) record it beside their
    readings, so that readings of different days (or hours, on a shared host) can be
    compared."""
    _, cpu = _children(1, iterations)
    return {
        "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "cpus": os.cpu_count(),
        "cpu_model": _cpu_model(),
        "platform": platform.platform(),
        "python": platform.python_version(),
        "spin_iterations": iterations,
        "spin_cpu_s": cpu[0],
        "render_ms": render_ms(),
    }


def stamp_markdown(m: dict) -> str:
    """One sentence of a report: where and when its readings were taken."""
    return (
        f"Measured {m['date_utc']} on {m['cpus']} cores of {m['cpu_model']} ({m['platform']}, "
        f"Python {m['python']}); the machine's speed then: {m['spin_cpu_s']:.2f} s of CPU for "
        f"the fixed loop of `benchmarks/machine_ceiling.py` ({m['spin_iterations']:,} steps)"
        + (
            f", {m['render_ms']:.2f} ms for an empty 320 x 240 frame of the tiny renderer"
            if "render_ms" in m
            else ""
        )
        + " (lower is faster; the host is shared, and both move from hour to hour)."
    )


def markdown(res: dict) -> str:
    """The calibration's paragraph of ``reports/benchmarks.md``."""
    sp = ", ".join(f"{r['speedup_2']:.2f}" for r in res["readings"])
    cr = ", ".join(f"{r['cpu_ratio']:.2f}" for r in res["readings"])
    alone = statistics.median(r["alone_cpu_s"] for r in res["readings"])
    return (
        "## The machine's ceiling (context, `benchmarks/machine_ceiling.py`)\n\n"
        f"A fixed pure-Python loop ({res['iterations']:,} steps, {alone:.2f} s of CPU alone, "
        "sharing nothing: no I/O, no memory traffic to speak of) in a forked child alone and as "
        f"two children at once, {res['pairs']} pairs in ABBA order: two at once do "
        f"**{res['speedup_2_median']:.2f}×** the work of one in the same wall time (median; "
        f"readings {sp}), each of the two taking {res['cpu_ratio_median']:.2f}× the lone "
        f"child's CPU time (readings {cr}). That is what this VM gives two workers when they "
        "share nothing; the sweeps' speed-ups above are measured, not corrected by it.\n"
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--iterations", type=int, default=ITERATIONS)
    ap.add_argument("--json", action="store_true", help="print the JSON record too")
    a = ap.parse_args()
    res = measure(a.pairs, a.iterations)
    print(markdown(res))
    if a.json:
        print(json.dumps(res, indent=1))


if __name__ == "__main__":
    main()
