"""Progress of a run: a tqdm bar on a terminal, one plain line per converged step otherwise.

A progress bar rewrites its line with carriage returns, which fills log files and CI output
with noise; so the bar is drawn only when the stream is a terminal, and a redirected stream
gets one complete line per converged step instead.
"""

from __future__ import annotations

import sys

from tqdm import tqdm


def is_terminal(stream) -> bool:
    """True when ``stream`` is an interactive terminal."""
    isatty = getattr(stream, "isatty", None)
    try:
        return bool(isatty and isatty())
    except (ValueError, OSError):  # a closed stream
        return False


class StepProgress:
    """Progress of one phase of a run, from ``initial`` to ``total`` (units of the phase).

    ``enabled = False``: silent.  On a terminal: a tqdm bar (``desc``, ``bar_format``).
    Otherwise :meth:`update` writes its ``line`` (one per converged step) to ``stream``.
    """

    def __init__(self, total: float, initial: float, desc: str, bar_format: str,
                 enabled: bool = True, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.enabled = enabled
        self.bar = None
        if enabled and is_terminal(self.stream):
            self.bar = tqdm(total=total, initial=initial, desc=desc, leave=False,
                            bar_format=bar_format, file=self.stream)

    def update(self, increment: float, line: str) -> None:
        """A step converged: advance the bar by ``increment``, or write ``line``."""
        if self.bar is not None:
            self.bar.update(increment)
        elif self.enabled:
            print(line, file=self.stream, flush=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
