"""Errors raised on bad input.

Every error names the file (and, where known, the line or column) and says what to do about it.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["InputError", "UnsupportedError"]


class InputError(ValueError):
    """A file, or a value in it, that knee_ocp cannot use.

    Parameters
    ----------
    message : str
        What is wrong.
    path : str or Path, optional
        The file the problem is in.
    line : int, optional
        1-based line number in ``path``.
    column : str or int, optional
        Column label or 1-based column number.
    fix : str, optional
        What the user should do about it.
    """

    def __init__(self, message, *, path=None, line=None, column=None, fix=None):
        self.path = None if path is None else Path(path)
        self.line = line
        self.column = column
        self.fix = fix
        where = ""
        if path is not None:
            where = f"{path}"
            if line is not None:
                where += f", line {line}"
            if column is not None:
                where += f", column {column!r}" if isinstance(column, str) else f", column {column}"
            where += ": "
        text = where + message
        if fix:
            text += f" ({fix})"
        super().__init__(text)


class UnsupportedError(InputError):
    """A component the toolkit recognises but does not implement yet."""
