"""Errors that reach the user: each names the field, the value and what is allowed."""


class InputError(ValueError):
    """Bad user input (scene field, CLI option, image frame, ...).

    The message is complete and meant to be printed as is, without a traceback.
    """

    def __init__(self, field: str, value, allowed: str):
        self.field = field
        self.value = value
        self.allowed = allowed
        super().__init__(f"{field} = {value!r}: {allowed}")


class LinearSolverError(RuntimeError):
    """A linear solve failed (singular matrix, no convergence, ...); Newton treats it as a
    failed iteration, so the load step is cut back."""
