"""Errors a user can act on. The CLI turns each into a message and exit code 2."""


class LavastructError(Exception):
    """Base of every error that carries a user-facing message."""


class SceneError(LavastructError):
    """The scene file (or an override, or a file it names) is invalid."""


class BlowUpError(LavastructError):
    """The simulation became unphysical (NaN, runaway velocity, collapsed time step)."""
