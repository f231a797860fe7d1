"""The one path-safety rule for every name and path that comes from an input.

Inputs name other files: a scene name in ``parameters.cfg`` or an ``.h5`` attribute becomes
``<scene>.png`` in a report and ``disp_maps/<scene>.pfm`` in a submission, a dataset manifest
names its light fields, a folder holds view images that may be symbolic links. lfsynth treats
every such name as untrusted (docs/format.md, "Reading untrusted files"):

* :func:`plain_name`: a name used as one file name must be exactly one plain path component: not
  empty, not ``.`` or ``..``, no ``/`` or ``\\``, no control character, not starting with a dot
  (no hidden files, no ``..x``), at most :data:`MAX_NAME_CHARS` characters.
* :func:`inside`: a file reached through a folder the user named (a view of an import folder, a
  prediction of a submission, a file a manifest names) must lie inside that folder once every
  symbolic link is resolved; a link out of the folder is refused, never followed.
"""

from __future__ import annotations

import os
import re

from lfsynth.core.errors import InputError, shown

#: Longest name taken as one file name.
MAX_NAME_CHARS = 200
_CONTROL = re.compile(r"[\x00-\x1f\x7f]")


def plain_name(name, source: str | os.PathLike, what: str = "name") -> str:
    """``name`` when it is safe as one file name in a folder lfsynth writes or reads (see the
    module docstring).

    Args:
        name: the name (a ``str``) as the input gives it.
        source: the file or folder the name comes from, for the message.
        what: what the name is, for the message (e.g. ``"scene name"``).

    Raises:
        InputError: naming ``source``, when the name is not one plain path component.
    """
    problem = None
    if not isinstance(name, str) or not name.strip():
        problem = "is empty or not text"
    elif len(name) > MAX_NAME_CHARS:
        problem = f"is {len(name)} characters long (at most {MAX_NAME_CHARS})"
    elif "/" in name or "\\" in name:
        problem = "holds a path separator"
    elif _CONTROL.search(name):
        problem = "holds a control character"
    elif name.startswith("."):
        problem = "starts with a dot"
    elif os.path.isabs(name):
        problem = "is an absolute path"
    if problem:
        raise InputError(
            source,
            f"{what} {shown(name, 60)} {problem}; lfsynth uses it as a file name, and only "
            "a plain name may be",
        )
    return name


def inside(
    folder: str | os.PathLike,
    path: str | os.PathLike,
    source: str | os.PathLike | None = None,
    what: str = "file",
) -> str:
    """The real path of ``path`` (relative to ``folder``, or absolute), when it lies inside
    ``folder`` once every symbolic link of both is resolved.

    Args:
        folder: the folder the user named (an import folder, a submission, a manifest's folder).
        path: a file in it, as found there or as an input names it.
        source: what names ``path``, for the message (default ``path`` itself).
        what: what ``path`` is, for the message (e.g. ``"view"``, ``"prediction"``).

    Raises:
        InputError: ``path`` is, or passes through, a link (or ``..``) that leads out of
            ``folder``.
    """
    root = os.path.realpath(os.fspath(folder))
    target = os.path.realpath(os.path.join(root, os.fspath(path)))
    if os.path.commonpath([root, target]) != root:
        where = os.fspath(path)
        raise InputError(
            source if source is not None else where,
            f"{what} {shown(where, 80)} leads to {shown(target, 80)}, outside {root}; "
            "lfsynth follows no link or path out of the folder it was given",
        )
    return target


#: Most entries :func:`check_links` looks at in one folder tree.
MAX_FOLDER_ENTRIES = 100_000


def check_links(folder: str | os.PathLike, what: str = "folder", depth: int = 2) -> None:
    """Refuse a folder the user named when any entry in it (down to ``depth`` levels of
    sub-folders, links to folders not entered) is a symbolic link that leads out of it.

    Raises:
        InputError: naming the link and where it leads, or a tree of more than
            :data:`MAX_FOLDER_ENTRIES` entries.
    """
    root = os.fspath(folder)
    pending, seen = [(root, 0)], 0
    while pending:
        current, level = pending.pop()
        try:
            entries = list(os.scandir(current))
        except OSError as exc:
            raise InputError(current, f"cannot list the {what} ({exc.strerror or exc})") from None
        seen += len(entries)
        if seen > MAX_FOLDER_ENTRIES:
            raise InputError(root, f"the {what} holds more than {MAX_FOLDER_ENTRIES} entries")
        for entry in entries:
            if entry.is_symlink():
                inside(root, entry.path, entry.path, "link")
            elif level < depth and entry.is_dir(follow_symlinks=False):
                pending.append((entry.path, level + 1))
