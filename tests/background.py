"""The suite's long subprocess jobs, started at collection and run beside the other tests.

Most of the suite runs on one core (one test at a time, much of it Python,
subprocess start-up and rendering), so the second core of a 2-core machine
idles. The few tests whose work is one long command of their own (the docs
build, the quick demo pipeline, the coarse plunge-pool run, the 60-row tank at rest) have it started here as soon as they are
collected, at the lowest CPU priority (``nice 19``: it takes only the time the
other tests leave), and their tests are moved to the end of the run, where
they wait for its result. A job's kernels run on one thread (numba's
OpenMP workers would only contend with the foreground's). Nothing starts for
a test that is not selected; a job still running at the end of the session is
killed, and its scratch folder removed.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Job:
    """One command that the tests under ``users`` (node id prefixes) read the result of."""

    users: tuple[str, ...]
    argv: object            # callable: the job's scratch folder -> the command line
    proc: subprocess.Popen | None = None
    folder: Path | None = None
    result: tuple | None = field(default=None, repr=False)


def _docs(folder: Path) -> list[str]:
    return [sys.executable, "-m", "sphinx", "-q", "-b", "html", "-D", "plot_gallery=0",
            "-d", str(folder / "doctrees"), str(ROOT / "docs"), str(folder / "html")]


def _demo(folder: Path) -> list[str]:
    return [sys.executable, str(ROOT / "gallery" / "demo.py"), "--quick", "--run", str(folder / "run"),
            "--out", str(folder / "out")]


def _pool(folder: Path) -> list[str]:
    from conftest import POOL_SETS

    sets = [x for s in POOL_SETS for x in ("--set", s)]
    return [sys.executable, "-m", "sim", "run", "falling_water", "--out", str(folder / "run"), "--quiet", *sets]


def _tank(folder: Path) -> list[str]:
    from test_tank_at_rest import SUITE_TANK, tank_sets

    sets = [x for s in tank_sets(*SUITE_TANK) for x in ("--set", s)]
    return [sys.executable, "-m", "sim", "run", "hydrostatic", "--out", str(folder / "run"), "--quiet", *sets]


JOBS = {
    "docs": Job(users=("tests/test_docs.py::",), argv=_docs),
    "demo": Job(users=("tests/test_demo.py::test_demo_quick_pipeline",), argv=_demo),
    "tank": Job(users=("tests/test_tank_at_rest.py::test_tank_of_60_rows_stays_at_rest",), argv=_tank),
    "pool": Job(users=tuple(f"tests/test_pool.py::{t}" for t in (
        "test_mass_is_exact_and_water_leaves_over_the_sill", "test_pool_level_settles_near_the_sill_crest",
        "test_splash_births_are_counted_apart_from_the_jet", "test_each_splash_class_takes_its_impact_speed",
        "test_mist_from_the_pool_run_has_splash_classes")) + ("tests/test_fuzz.py::test_edited_picture_files",
                                                             "tests/test_fuzz.py::test_report_the_count"),
               argv=_pool),
}


def _uses(item, job: Job) -> bool:
    return any(item.nodeid.startswith(u) for u in job.users)


def start(items: list) -> None:
    """Start the job of every selected user and move its users to the end of ``items``."""
    late = []
    for job in JOBS.values():
        mine = [it for it in items if _uses(it, job)]
        if not mine or job.proc is not None:
            continue
        job.folder = Path(tempfile.mkdtemp(prefix="fw-suite-job-"))
        env = dict(os.environ, NUMBA_NUM_THREADS="1", OMP_NUM_THREADS="1")
        nice = ["nice", "-n", "19"] if shutil.which("nice") else []
        job.proc = _launch(nice + [str(a) for a in job.argv(job.folder)], job.folder, env)
        late += mine
    if late:
        ids = {id(it) for it in late}
        items[:] = [it for it in items if id(it) not in ids] + late


def wait(name: str, timeout: float = 900.0) -> tuple[int, str, str, Path]:
    """The job's (return code, stdout, stderr, scratch folder), once it has ended."""
    job = JOBS[name]
    if job.proc is None:                  # run on its own (not through the collection): start it now
        job.folder = Path(tempfile.mkdtemp(prefix="fw-suite-job-"))
        job.proc = _launch([str(a) for a in job.argv(job.folder)], job.folder, dict(os.environ))
    if job.result is None:
        job.proc.wait(timeout=timeout)
        out, err = ((job.folder / f"job.{k}").read_text(errors="replace") for k in ("stdout", "stderr"))
        job.result = (job.proc.returncode, out, err, job.folder)
    return job.result


def _launch(argv: list[str], folder: Path, env: dict) -> subprocess.Popen:
    """Start ``argv`` with its output in files of ``folder`` (a pipe nobody reads until the
    test comes would stop the job once it filled)."""
    with open(folder / "job.stdout", "wb") as out, open(folder / "job.stderr", "wb") as err:
        return subprocess.Popen(argv, cwd=ROOT, env=env, stdout=out, stderr=err)


def stop_all() -> None:
    """Kill what still runs and remove every job's scratch folder."""
    for job in JOBS.values():
        if job.proc is not None and job.proc.poll() is None:
            job.proc.kill()
            job.proc.wait()
        if job.folder is not None:
            shutil.rmtree(job.folder, ignore_errors=True)
