"""JSON documents from untrusted files: bounded nesting, one-line errors naming the file."""

from __future__ import annotations

import json
import os
import re

from lfsynth.core import limits
from lfsynth.core.errors import InputError

_BRACKETS = re.compile(r"[^\[\]{}]+")


def parse_json(raw, path: str | os.PathLike, where: str = "", expect: type | None = dict):
    """A JSON document from ``raw`` (str or bytes) that must be of type ``expect`` (None: any).

    Raises:
        InputError: naming ``path`` (and ``where`` inside it) for text that is not UTF-8 or not
            JSON, a document of another type, or one nested deeper than
            :data:`lfsynth.core.limits.MAX_NESTING` levels (checked before parsing, so a deeply
            nested file cannot exhaust the parser's recursion).
    """
    label = f"{where} " if where else ""
    try:
        text = raw.decode("utf-8") if isinstance(raw, (bytes, bytearray)) else str(raw)
    except UnicodeDecodeError:
        raise InputError(path, f"{label}is not UTF-8 text (JSON expected)") from None
    if nesting(text) > limits.MAX_NESTING:
        raise InputError(path, f"{label}is JSON nested deeper than {limits.MAX_NESTING} levels")
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as exc:
        raise InputError(
            path, f"{label}is not valid JSON ({str(exc).splitlines()[0][:80]})"
        ) from None
    if expect is not None and not isinstance(doc, expect):
        raise InputError(
            path, f"{label}is JSON of type {type(doc).__name__}, expected {expect.__name__}"
        )
    return doc


def nesting(text: str) -> int:
    """An upper bound of the nesting depth of a JSON text (brackets inside strings count too)."""
    depth = deepest = 0
    for char in _BRACKETS.sub("", text):
        if char == "[" or char == "{":
            depth += 1
            if depth > deepest:
                deepest = depth
        elif char == "]" or char == "}":
            depth -= 1
    return deepest
