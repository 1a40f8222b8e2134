"""Errors that the command line turns into one clear sentence and an exit code.

`UserError` is anything a user can fix (a bad parameter, a missing file, an
unwritable folder); `DivergenceError` is a run that stopped because the state
went bad, carrying the step, the time and the reason. Neither should ever
reach the user as a traceback: `sim.cli` and `mistviz.cli` catch both.
"""

from __future__ import annotations

import argparse


class UserError(Exception):
    """A problem the user can fix; the message names the problem and the fix."""


class DivergenceError(RuntimeError):
    """The simulation state went bad (NaN, blow-up, solver failure).

    Parameters
    ----------
    step, t : the step number and simulated time (s) at which it was detected.
    reason : one sentence saying what went wrong.
    """

    def __init__(self, step: int, t: float, reason: str):
        self.step = int(step)
        self.t = float(t)
        self.reason = reason
        super().__init__(f"the run diverged at step {self.step} (t = {self.t:.6g} s): {reason}")


class Interrupted(Exception):
    """The run was asked to stop (Ctrl-C, SIGTERM) and stopped at a step boundary.

    Parameters
    ----------
    signum : the signal (2 for SIGINT, 15 for SIGTERM); the command line exits
        with ``128 + signum``.
    t : the simulated time (s) where the run stopped.
    t_resume : the time of the last checkpoint, where ``--resume`` continues.
    """

    def __init__(self, signum: int, t: float, t_resume: float):
        self.signum = int(signum)
        self.t = float(t)
        self.t_resume = float(t_resume)
        super().__init__(f"stopped by signal {self.signum} at t = {self.t:.6g} s")


class OneLineParser(argparse.ArgumentParser):
    """Argument errors as one sentence and exit code 2 (no usage block);
    every command line of the toolkit uses it, sub-commands included."""

    def error(self, message: str):  # noqa: D401 - argparse hook
        msg = message[0].upper() + message[1:] if message else "Bad arguments"
        self.exit(2, f"error: {msg.rstrip('.')}; see '{self.prog} --help'.\n")


def run_command(fn, *args, interrupted: str = "interrupted; the files written so far are whole.",
                diverged_suffix: str = "") -> int:
    """Call ``fn(*args)`` and turn what it raises into one sentence and an exit code.

    The one exception-to-exit-code block of every command line of the
    toolkit: :class:`UserError` 2, :class:`DivergenceError` 3, a POV-Ray or
    other tool failure (``RuntimeError``) 1, Ctrl-C 130, a closed pipe 0;
    otherwise ``fn``'s own return value (None is 0).
    """
    import sys

    try:
        return int(fn(*args) or 0)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except DivergenceError as exc:
        print(f"error: {exc}{diverged_suffix}", file=sys.stderr)
        return 3
    except BrokenPipeError:
        return 0
    except KeyboardInterrupt:
        print(interrupted, file=sys.stderr)
        return 130
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1


def process_exit_code(rc: int) -> int:
    """``rc``, after letting the process skip its final garbage collection.

    For the ``__main__`` of each command line and the ``falling-water`` console
    script only, once the command has returned: every file it wrote is closed
    and renamed by then. A process that has loaded VTK, PyVista, matplotlib and
    numba spends about half a second at exit collecting their millions of
    objects, which the operating system frees at once anyway; with the objects
    frozen (:func:`gc.freeze`) the exit takes a few milliseconds. ``atexit``
    handlers still run and standard output and error are still flushed.
    """
    import gc

    gc.freeze()
    return int(rc or 0)
