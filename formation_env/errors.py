"""Exception hierarchy of ``formation_env``.

Every error subclasses a built-in (``ValueError`` or ``TypeError``), so callers that
already catch those keep working, while callers that care can catch the specific class.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable


class FormationEnvError(Exception):
    """Base class of every error raised on purpose by this package."""


class InvalidArgumentError(FormationEnvError, ValueError):
    """An argument has the right type but a value outside what is allowed."""


class ArgumentTypeError(FormationEnvError, TypeError):
    """An argument has the wrong type (a str where a number is expected, a dict for a dataclass)."""


class ShapeError(FormationEnvError, ValueError):
    """An array has the wrong shape."""


class DisconnectedGraphError(InvalidArgumentError):
    """A formation graph is not connected (the thesis's connectivity assumption 5.2)."""


class NoEquilibriumError(FormationEnvError, ArithmeticError):
    """The open-loop Nash equilibrium does not exist for the requested horizon.

    Raised when the coupled Riccati solution escapes to infinity inside [0, T].
    """


class UnknownScenarioError(FormationEnvError, KeyError):
    """No scenario is registered under the requested ID."""

    def __str__(self) -> str:  # KeyError quotes its message; keep it readable.
        return str(self.args[0]) if self.args else ""


def did_you_mean(name: str, choices: Iterable[str]) -> str:
    """Return a ``" Did you mean 'x'?"`` hint, or an empty string."""
    close = difflib.get_close_matches(name, list(choices), n=3, cutoff=0.5)
    if not close:
        return ""
    return " Did you mean " + " or ".join(repr(c) for c in close) + "?"


def reject_unknown(kind: str, given: Iterable[str], allowed: Iterable[str]) -> None:
    """Raise :class:`ArgumentTypeError` naming every unknown keyword and the allowed ones."""
    allowed = sorted(allowed)
    unknown = sorted(set(given) - set(allowed))
    if unknown:
        hints = "".join(did_you_mean(u, allowed) for u in unknown)
        # Python's own wording too: wrappers that drop an argument the env does not take match
        # on it (TorchRL's GymEnv retries without ``frameskip`` on "unexpected keyword argument")
        python = ", ".join(f"unexpected keyword argument {u!r}" for u in unknown)
        raise ArgumentTypeError(
            f"unknown {kind} {', '.join(map(repr, unknown))} ({python}); "
            f"expected one of {', '.join(allowed)}.{hints}"
        )


class UnknownPolicyError(FormationEnvError, KeyError):
    """No policy is registered under the requested name."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class PolicyMismatchError(InvalidArgumentError):
    """A policy built for one scenario is used on a scenario with another dt, u_max or team."""


class UnstableSamplingError(InvalidArgumentError):
    """The controller's loop, sampled at the scenario's dt, is unstable."""
