"""Why a recording cannot be analysed, with the exit code that says so."""

from __future__ import annotations


class AnalysisError(Exception):
    """The recording cannot give metrics; ``str`` says what was found instead.

    ``code`` is the exit code for it: 2 for bad usage (a directory, a missing file, a config
    that is not the recording's formation, an ``--out`` that cannot be written), 1 for a file
    that cannot give metrics.
    """

    def __init__(self, message: str, code: int = 1) -> None:
        super().__init__(message)
        self.code = code
