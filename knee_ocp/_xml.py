"""XML reading with line numbers, for error messages that point into the user's file.

``parse(path)`` returns an ``xml.etree.ElementTree`` root whose elements carry ``sourceline``.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from xml.parsers import expat
from pathlib import Path

import numpy as np

from knee_ocp.errors import InputError

__all__ = ["parse", "line_of", "text", "child_text", "floats", "child_floats", "child_bool"]


class _Element(ET.Element):
    """An element that can carry its ``sourceline``."""


def parse(path) -> ET.Element:
    """Parse an XML file, recording each element's line as ``element.sourceline``.

    Raises
    ------
    InputError
        The file is missing or is not well-formed XML (with the line and column of the fault).
    """
    path = Path(path)
    if not path.is_file():
        raise InputError("file not found", path=path, fix="check the path, relative to the setup file's folder")
    builder = ET.TreeBuilder(element_factory=_Element)
    parser = expat.ParserCreate()

    def start(tag, attrs):
        elem = builder.start(tag, attrs)
        elem.sourceline = parser.CurrentLineNumber

    parser.StartElementHandler = start
    parser.EndElementHandler = builder.end
    parser.CharacterDataHandler = builder.data
    parser.buffer_text = True
    try:
        with open(path, "rb") as f:
            parser.ParseFile(f)
        return builder.close()
    except expat.ExpatError as exc:
        raise InputError(f"malformed XML: {expat.ErrorString(exc.code)}", path=path, line=exc.lineno,
                         column=exc.offset + 1, fix="repair the file (an unclosed or mismatched tag?)") from None


def line_of(elem) -> int | None:
    """1-based line of an element parsed with :func:`parse`, else None."""
    return getattr(elem, "sourceline", None)


def text(elem) -> str:
    return (elem.text or "").strip() if elem is not None else ""


def child_text(elem, tag: str, default: str | None = None) -> str | None:
    """Stripped text of the first direct child ``tag``, or ``default`` when absent."""
    c = elem.find(tag)
    if c is None:
        return default
    return text(c)


def floats(elem, path, n: int | None = None) -> np.ndarray:
    """The whitespace-separated numbers of an element, checked for count and finiteness."""
    raw = text(elem).split()
    try:
        values = np.array([float(v) for v in raw], dtype=float)
    except ValueError:
        raise InputError(f"<{elem.tag}> holds {text(elem)!r}, not numbers", path=path, line=line_of(elem),
                         fix="write plain decimal numbers separated by spaces") from None
    if n is not None and values.size != n:
        raise InputError(f"<{elem.tag}> has {values.size} numbers, expected {n}", path=path, line=line_of(elem),
                         fix=f"give exactly {n} numbers")
    if not np.all(np.isfinite(values)):
        raise InputError(f"<{elem.tag}> holds a NaN or infinite value", path=path, line=line_of(elem),
                         fix="replace it with a finite number")
    return values


def child_floats(elem, tag: str, path, n: int | None = None, default=None) -> np.ndarray:
    c = elem.find(tag)
    if c is None or not text(c):
        if default is None:
            raise InputError(f"<{elem.tag} name={elem.get('name')!r}> lacks <{tag}>", path=path, line=line_of(elem),
                             fix=f"add a <{tag}> element")
        return np.asarray(default, dtype=float)
    return floats(c, path, n)


def child_bool(elem, tag: str, default: bool) -> bool:
    t = child_text(elem, tag)
    if t is None or t == "":
        return default
    return t.lower() in ("true", "1", "yes")
