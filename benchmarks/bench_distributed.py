"""Serial against Dask (a LocalCluster of N processes), side by side: a POV-Ray draft
animation, a parameter sweep, the scheduler's overhead per task, and a worker killed
in mid-animation.

Usage::

    python benchmarks/bench_distributed.py [RUN] [--frames 48] [--width 640 --height 360]
                                           [--points 8] [--workers 2] [--no-kill]

``RUN``: a falling-water run folder whose last ``--frames`` frames make the movie
(without it, a dam break is simulated first and every frame is used). The sweep is
``--points`` coarse falling-water runs (d = 2 cm, 1 s) over a grid of ``Tu`` and ``q``.
Printed: the wall time of each piece of work serially and on Dask, the speed-up,
the time of one task (serial wall over tasks), the scheduler's overhead per task
(Dask wall x workers minus the serial wall, over the tasks; it holds the workers'
start-up, the loads and the idle tail as well), the round trip of a no-op task, and
for the killed worker: whether the movie completed, whether its bytes equal the
serial movie's, and the wall time it cost. Takes about ten minutes on 2 cores.
"""

from __future__ import annotations

import argparse
import os
import signal
import tempfile
import threading
import time
import warnings
from pathlib import Path

import sim
from sim import sweep
from sim.distributed import client


def _noop(i: int) -> int:
    return i


def _killer(c, folder: Path, after: int, log: dict) -> threading.Thread:
    """A thread that SIGKILLs one worker process once ``after`` frames are in ``folder``."""
    pids = sorted(c.run(os.getpid).values())

    def watch():
        while len(list(folder.glob("frame_*.png"))) < after:
            if log.get("stop"):
                return
            time.sleep(0.05)
        os.kill(pids[-1], signal.SIGKILL)
        log["killed"] = pids[-1]
        log["at_frames"] = len(list(folder.glob("frame_*.png")))

    th = threading.Thread(target=watch, daemon=True)
    th.start()
    return th


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("run", nargs="?", help="a falling-water run folder (default: simulate a dam break)")
    ap.add_argument("--frames", type=int, default=48)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=360)
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-kill", action="store_true", help="leave out the killed-worker movie")
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    from mistviz.animate import animate, run_frames

    n = args.workers
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        if args.run:
            run = Path(args.run)
            total = len(run_frames(run))
            frames = list(range(max(0, total - args.frames), total))
        else:
            run = tmp / "run"
            sim.run("dam_break", run, d=0.015, t_end=0.02 * (args.frames - 1), output_dt=0.02, progress=False)
            frames = None
        kw = dict(width=args.width, height=args.height, backend="povray", quality="draft", frames=frames)
        tasks = args.frames
        t0 = time.perf_counter()
        animate(run, tmp / "serial.mp4", **kw)
        t_serial = time.perf_counter() - t0
        serial_bytes = (tmp / "serial.mp4").read_bytes()

        values = [f"{0.005 * i:g}" for i in range(max(1, args.points // 2))]
        grid = {"Tu": values, "q": ["0.04", "0.05"]} if args.points > 1 else {"Tu": values}
        sets = {"d": "0.02", "tank_depth": "0.4", "t_end": "1.0", "output_dt": "0.05"}
        points = len(values) * len(grid.get("q", [1]))
        t0 = time.perf_counter()
        sweep.sweep("falling_water", tmp / "sw_serial", grid, sets, progress=False)
        s_serial = time.perf_counter() - t0

        with client(workers=n, quiet=True) as c:
            c.submit(_noop, -1).result()
            t0 = time.perf_counter()
            futs = c.map(_noop, range(200), pure=False)
            c.gather(futs)
            noop = (time.perf_counter() - t0) / 200
            t0 = time.perf_counter()
            animate(run, tmp / "dask.mp4", client=c, **kw)
            t_dask = time.perf_counter() - t0
            same = (tmp / "dask.mp4").read_bytes() == serial_bytes
            t0 = time.perf_counter()
            sweep.sweep("falling_water", tmp / "sw_dask", grid, sets, client=c, progress=False)
            s_dask = time.perf_counter() - t0
            kill = {}
            if not args.no_kill:
                c.wait_for_workers(n, timeout=120)
                th = _killer(c, tmp / "killed_frames", max(1, tasks // 4), kill)
                t0 = time.perf_counter()
                animate(run, tmp / "killed.mp4", client=c, **kw)
                t_kill = time.perf_counter() - t0
                kill["stop"] = True
                th.join(timeout=5)
                kill["same"] = (tmp / "killed.mp4").read_bytes() == serial_bytes
                kill["wall"] = t_kill

    print(f"load before: {os.getloadavg()[0]:.1f}; workers: {n} processes of 1 thread")
    print(f"{'work':<40}{'serial s':>10}{'dask s':>9}{'speed-up':>10}{'task s':>9}{'overhead/task s':>17}")
    for name, k, ts, td in ((f"{tasks}-frame POV-Ray draft movie {args.width}x{args.height}", tasks,
                             t_serial, t_dask),
                            (f"{points}-point falling-water sweep (d 2 cm, 1 s)", points, s_serial, s_dask)):
        print(f"{name:<40}{ts:>10.1f}{td:>9.1f}{ts / td:>10.2f}{ts / k:>9.2f}{(td * n - ts) / k:>17.3f}")
    print(f"no-op task round trip: {noop * 1e3:.2f} ms")
    print(f"Dask movie bytes equal to the serial one: {same}")
    if kill:
        if "killed" in kill:
            print(f"killed worker pid {kill['killed']} with {kill['at_frames']} of {tasks} frames done: movie "
                  f"completed in {kill['wall']:.1f} s ({kill['wall'] - t_dask:+.1f} s against the Dask movie), "
                  f"bytes equal to the serial one: {kill['same']}")
        else:
            print("the movie finished before a worker could be killed; use more --frames")


if __name__ == "__main__":
    main()
