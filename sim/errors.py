"""Errors that the command line turns into one clear sentence and an exit code.

`UserError` is anything a user can fix (a bad parameter, a missing file, an
unwritable folder); `DivergenceError` is a run that stopped because the state
went bad, carrying the step, the time and the reason. Neither should ever
reach the user as a traceback: `sim.cli` and `mistviz.cli` catch both.
"""

from __future__ import annotations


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
