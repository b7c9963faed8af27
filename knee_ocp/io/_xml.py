"""Small helpers for OpenSim XML documents: parsing with line numbers, typed values, paths."""

from __future__ import annotations

import math
import os
import xml.etree.ElementTree as ET
from pathlib import Path, PureWindowsPath
from xml.parsers import expat

from knee_ocp.errors import InputError

UNASSIGNED = ("", "unassigned")

FilePath = Path | PureWindowsPath


class Element(ET.Element):
    """An ElementTree element that knows its source line (``.line``, 1-based)."""

    line: int | None = None


def parse(path) -> ET.Element:
    """Parse ``path`` into elements that carry ``.line`` (1-based source line)."""
    path = Path(path)
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise InputError("file not found", path=path, fix="check the path") from None
    except IsADirectoryError:
        raise InputError("is a folder, not an XML file", path=path) from None
    except OSError as exc:
        raise InputError(f"cannot read the file: {exc.strerror}", path=path) from None

    parser = expat.ParserCreate()
    stack: list[ET.Element] = []
    root: list[ET.Element] = []

    def start(tag, attrib):
        element = Element(tag, attrib)
        element.line = parser.CurrentLineNumber
        element.text = ""
        if stack:
            stack[-1].append(element)
        else:
            root.append(element)
        stack.append(element)

    def end(tag):
        stack.pop()

    def chars(data):
        if stack:
            stack[-1].text += data

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.CharacterDataHandler = chars
    try:
        parser.Parse(raw, True)
    except expat.ExpatError as exc:
        raise InputError(
            f"malformed XML: {expat.ErrorString(exc.code)}",
            path=path,
            line=exc.lineno,
            column=exc.offset + 1,
            fix="repair the XML (an unclosed or misspelt tag?)",
        ) from None
    if not root:
        raise InputError("no XML element", path=path)
    return root[0]


def find_tool(root: ET.Element, tags, path) -> ET.Element:
    """The first element named one of ``tags``: the root itself or a child of OpenSimDocument."""
    if root.tag in tags:
        return root
    if root.tag == "OpenSimDocument":
        for child in root:
            if child.tag in tags:
                return child
    raise InputError(
        f"no {' or '.join(tags)} element (found <{root.tag}>)",
        path=path,
        line=getattr(root, "line", None),
        fix="is this the right kind of setup file?",
    )


def text(element: ET.Element, tag: str, default: str | None = None) -> str | None:
    child = element.find(tag)
    if child is None:
        return default
    return " ".join((child.text or "").split())


def line_of(element: ET.Element, tag: str | None = None):
    if tag is not None:
        child = element.find(tag)
        if child is not None:
            element = child
    return getattr(element, "line", None)


def as_float(element, tag, path, default=None) -> float | None:
    value = text(element, tag)
    if value is None or value == "":
        return default
    try:
        return _float(value)
    except ValueError:
        raise InputError(
            f"<{tag}> {value!r} is not a number", path=path, line=line_of(element, tag)
        ) from None


def as_floats(element, tag, path, count, default=None):
    value = text(element, tag)
    if value is None or value == "":
        return default
    try:
        numbers = tuple(_float(v) for v in value.split())
    except ValueError:
        numbers = ()
    if len(numbers) != count:
        raise InputError(
            f"<{tag}> {value!r}: expected {count} numbers", path=path, line=line_of(element, tag)
        )
    return numbers


def as_int(element, tag, path, default=None) -> int | None:
    value = as_float(element, tag, path, None)
    if value is None:
        return default
    if not math.isfinite(value) or value != int(value):
        raise InputError(f"<{tag}> {value!r} is not an integer", path=path, line=line_of(element, tag))
    return int(value)


def as_bool(element, tag, path, default=None) -> bool | None:
    value = text(element, tag)
    if value is None or value == "":
        return default
    word = value.lower()
    if word in ("true", "1", "yes"):
        return True
    if word in ("false", "0", "no"):
        return False
    raise InputError(
        f"<{tag}> {value!r}: expected true or false", path=path, line=line_of(element, tag)
    )


def as_list(element, tag) -> tuple[str, ...]:
    value = text(element, tag)
    return tuple(value.split()) if value else ()


def _float(value: str) -> float:
    word = value.strip().lower()
    if word in ("inf", "infinity", "+inf", "+infinity"):
        return math.inf
    if word in ("-inf", "-infinity"):
        return -math.inf
    result = float(word)
    if math.isnan(result):
        raise ValueError(value)
    return result


def resolve(value: str | None, base: Path) -> FilePath | None:
    """A file named in an OpenSim XML: None when unassigned, relative names from ``base``.

    Windows separators are accepted. An absolute Windows path (``D:\\data\\x.mot``) read on
    another system stays a PureWindowsPath: it names a file on the machine that wrote it.
    """
    if value is None or value.strip().lower() in UNASSIGNED:
        return None
    value = value.strip()
    windows = PureWindowsPath(value)
    if os.name != "nt" and (windows.drive or value.startswith("\\\\")):
        return windows
    posix = value.replace("\\", "/")
    path = Path(posix)
    return path if path.is_absolute() else base / path


def simple_children(element: ET.Element) -> dict[str, str]:
    """Every child without children of its own, tag to whitespace-normalised text."""
    return {child.tag: " ".join((child.text or "").split()) for child in element if len(child) == 0}
