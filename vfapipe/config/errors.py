"""The single exception type of the configuration layer.

A :class:`ConfigError` names the dotted YAML path of the offending value
(``structure.segments[0].length``, ``masses.payload.mass_kg``), says what was expected and,
when possible, how to fix it.  ``str(err)`` is one line meant to be shown to the user
without a traceback (the CLI exits with code 2).
"""

from __future__ import annotations


class ConfigError(Exception):
    """A configuration value that cannot be accepted.

    Attributes:
        path: dotted YAML path of the bad value (list indices in brackets), the
            override string for a malformed ``--set``, or the file for file-level errors.
        message: what is wrong, e.g. ``expected a number > 0 (m), got -3.0``.
        hint: how to fix it (may be empty).
    """

    def __init__(self, path: str, message: str, hint: str = "") -> None:
        self.path = path
        self.message = message
        self.hint = hint
        super().__init__(path, message, hint)

    def __str__(self) -> str:
        where = f"config error at {self.path}" if self.path else "config error"
        text = f"{where}: {self.message}"
        if self.hint:
            text += f" — fix: {self.hint}"
        return " ".join(text.split())

    def __repr__(self) -> str:
        return f"ConfigError(path={self.path!r}, message={self.message!r}, hint={self.hint!r})"
