"""Stop anywhere: runs and mist computations killed at random moments.

A run is killed with SIGKILL at seeded random moments (so some kills land
while a frame, its VTU, the pvd or the checkpoint is being written) and
resumed after each kill; ``sim mist`` is killed the same way. Afterwards the
folders hold only complete files, the resumed run is byte for byte the
uninterrupted one, and no process is left.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sim import io

#: long enough that five kills land before the run ends (about 2 s of stepping at 1.6k steps a second;
#: at t_end = 0.3 s a faster step let the run finish after two kills)
ARGS = ["--set", "d=0.02", "--set", "t_end=0.5", "--set", "output_dt=0.01", "--quiet"]
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file()}


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return Path(f"/proc/{pid}").exists() and "zombie" not in Path(f"/proc/{pid}/status").read_text().lower()


@pytest.mark.slow
def test_a_run_killed_five_times_at_random_resumes_to_the_same_bytes(tmp_path):
    straight = tmp_path / "straight"
    subprocess.run([sys.executable, "-m", "sim", "run", "hydrostatic", "--out", str(straight), *ARGS],
                   check=True, env=ENV, capture_output=True)
    out = tmp_path / "killed"
    rng = np.random.default_rng(7)
    kills = 0
    first = True
    while kills < 5:
        cmd = [sys.executable, "-m", "sim", "run", "hydrostatic", "--out", str(out), *ARGS]
        if not first:
            cmd.append("--resume")
        first = False
        p = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        # wait until it has started writing frames, then a random moment more
        deadline = time.time() + 120
        n0 = len(io.list_frames(out))
        while time.time() < deadline and len(io.list_frames(out)) <= n0 and p.poll() is None:
            time.sleep(0.005)
        time.sleep(float(rng.uniform(0.0, 0.25)))
        if p.poll() is not None:
            break                          # it finished before the kill
        p.send_signal(signal.SIGKILL)
        p.wait()
        kills += 1
        # between kills: every visible frame is whole (a reader never sees a half file)
        for f in io.list_frames(out):
            io.read_snapshot(f)
    r = subprocess.run([sys.executable, "-m", "sim", "run", "hydrostatic", "--out", str(out), "--resume",
                        *ARGS], env=ENV, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    print(f"{kills} kills before the run ended")
    assert kills >= 3, f"only {kills} kills landed before the run ended"
    a, b = _files(straight), _files(out)
    assert sorted(a) == sorted(b)                     # no temporaries or strays left
    for name in a:
        if name != "log.jsonl":                       # its wall_s column is the clock's
            assert a[name] == b[name], name
    assert [r["t"] for r in io.read_log(out)] == [r["t"] for r in io.read_log(straight)]


def test_a_killed_mist_leaves_the_old_file_or_nothing(tmp_path):
    out = tmp_path / "m"
    cmd = [sys.executable, "-m", "sim", "mist", "--out", str(out), "--set", "n_mist=200", "--quiet"]
    subprocess.run(cmd, check=True, env=ENV, capture_output=True)
    good = (out / "mist.npz").read_bytes()
    rng = np.random.default_rng(3)
    for _ in range(3):
        p = subprocess.Popen(cmd, env=ENV, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        time.sleep(float(rng.uniform(0.5, 3.0)))
        p.send_signal(signal.SIGKILL)
        p.wait()
        assert not _alive(p.pid)
        assert (out / "mist.npz").read_bytes() == good        # the old file, whole
    subprocess.run(cmd, check=True, env=ENV, capture_output=True)
    assert (out / "mist.npz").read_bytes() == good            # the same bytes again
    assert sorted(p.name for p in out.iterdir()) == ["mist.npz"]
