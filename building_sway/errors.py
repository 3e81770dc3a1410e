"""The project's exceptions, all of them: each subclasses a built-in and
:class:`BuildingSwayError`.

Bad input raises at once (a :class:`ParameterError` or :class:`SystemFileError`, which are
``ValueError``); a solver that fails returns ``success=False`` in its result, or raises
:class:`IntegrationError` when the caller asked for a strict run. The console script turns
every :class:`BuildingSwayError` into a one-line message and the exit code of its class
(:attr:`BuildingSwayError.exit_code`: 2 for bad input, 1 for a failed run).

The last four classes are control flow inside one module's loop and never reach a user.
"""

from __future__ import annotations

__all__ = ["BuildingSwayError", "ParameterError", "SystemFileError", "ResultStoreError",
           "IntegrationError", "CommandError", "FMUError", "FMIStatusError", "RunStopped",
           "AttemptFailed", "TooManyEvaluations", "SimulationTerminated"]


class BuildingSwayError(Exception):
    """Base of the project's exceptions."""

    #: Exit code of the console script for this kind of error.
    exit_code = 1


# --- bad input (exit code 2) --------------------------------------------------------------
class ParameterError(BuildingSwayError, ValueError):
    """An input is outside its valid range: the message names field, value, unit and range."""

    exit_code = 2


class SystemFileError(BuildingSwayError, ValueError):
    """An SSP system file is malformed or inconsistent (names the component and variable)."""

    exit_code = 2


class ResultStoreError(BuildingSwayError, ValueError):
    """A results directory is of another run, corrupt, or not a results directory."""

    exit_code = 2


# --- failed runs (exit code 1) --------------------------------------------------------------
class IntegrationError(BuildingSwayError, RuntimeError):
    """A time integration failed or diverged; the message says where (time) and why."""


class CommandError(BuildingSwayError, RuntimeError):
    """A command ran but failed (a solver reported ``success=False``)."""


class FMUError(BuildingSwayError, RuntimeError):
    """Building, loading or running an FMU failed."""


class FMIStatusError(FMUError):
    """An FMI call returned a status worse than a warning (Discard, Error, Fatal, Pending).

    Attributes: ``component``, ``function`` (e.g. ``"fmi2DoStep"``), ``status`` (int),
    ``time`` [s] (or None), ``fmu_messages`` (the FMU's recent log messages), ``status_name``.
    """

    def __init__(self, component: str, function: str, status: int, time: float | None,
                 fmu_messages: tuple[str, ...] = (), note: str = "", *,
                 status_name: str | None = None):
        self.component, self.function, self.status = component, function, int(status)
        self.time, self.fmu_messages = time, tuple(fmu_messages)
        self.status_name = status_name or str(status)
        when = "" if time is None else f" at t = {time:.9g} s"
        text = f"component {component!r} returned {self.status_name} in {function}{when}"
        if note:
            text += f" ({note})"
        if fmu_messages:  # first lines only (the full messages are in fmu_messages)
            text += "; FMU log: " + " | ".join(m.strip().splitlines()[0] if m.strip() else ""
                                               for m in fmu_messages[-3:])
        super().__init__(text)


# --- control flow inside one loop -----------------------------------------------------------
class RunStopped(BuildingSwayError, RuntimeError):
    """Ends a co-simulation run early: ``RunStopped(message, time)`` (divergence, step
    underflow); the master turns it into ``success=False``."""


class AttemptFailed(BuildingSwayError, RuntimeError):
    """Ends one attempt of global error control early (a discard, a diverging chain)."""


class SimulationTerminated(BuildingSwayError, RuntimeError):
    """An FMU asked to end the simulation: ``SimulationTerminated(component, time)``; the
    master ends the run there, successfully."""


class TooManyEvaluations(BuildingSwayError, RuntimeError):
    """Raised inside a right-hand side to stop a run that needs too many evaluations."""
