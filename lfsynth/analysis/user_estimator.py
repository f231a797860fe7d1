"""A user's estimator named on the command line: ``path/to/file.py:function`` or
``module:function`` (docs/estimators.md, "Your own estimator").

A module name is imported with the current folder first on the import path, as ``python -c``
does; a file is imported from its path, with its own folder first on the import path while it
loads (so that it can import its neighbours). Whatever the import raises is the input's
problem, reported in one line.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from collections.abc import Callable
from contextlib import contextmanager

from lfsynth.core.errors import InputError, shown


@contextmanager
def _first_on_path(folder: str):
    """``folder`` at the front of ``sys.path`` for the duration (where it was not already)."""
    added = folder not in sys.path
    if added:
        sys.path.insert(0, folder)
    try:
        yield
    finally:
        if added and folder in sys.path:
            sys.path.remove(folder)


def is_file_spec(module: str) -> bool:
    """Whether the part before ``:`` names a file (ends in ``.py`` or holds a path separator)."""
    return module.endswith(".py") or "/" in module or os.sep in module


def _module_from_file(spec: str, path: str):
    """The module of the Python file ``path``."""
    if not os.path.exists(path):
        raise InputError(spec, f"no such file {shown(path)}")
    if os.path.islink(path) or not os.path.isfile(path):
        raise InputError(spec, f"{shown(path)} is not a regular file (links are not followed)")
    if not path.endswith(".py"):
        raise InputError(spec, f"{shown(path)} is not a Python file (.py)")
    stem = os.path.splitext(os.path.basename(path))[0]
    name = f"lfsynth_user_estimator_{stem}"
    found = importlib.util.spec_from_file_location(name, os.path.abspath(path))
    if found is None or found.loader is None:
        raise InputError(spec, f"cannot load {shown(path)} as a module")
    module = importlib.util.module_from_spec(found)
    with _first_on_path(os.path.dirname(os.path.abspath(path))):
        sys.modules[name] = module
        try:
            found.loader.exec_module(module)
        except BaseException:
            sys.modules.pop(name, None)
            raise
    return module


def import_estimator(spec: str) -> Callable:
    """The function ``spec`` names (``file.py:function`` or ``module:function``).

    Raises:
        InputError: naming ``spec``, when it has no ``:function``, the file or module cannot
            be imported (whatever its code raises), or the name is missing or not callable.
    """
    module_name, sep, attr = spec.rpartition(":")
    if not sep or not module_name or not attr:
        raise InputError(spec, "expected module:function or path/to/file.py:function")
    try:
        if is_file_spec(module_name):
            module = _module_from_file(spec, module_name)
        else:
            with _first_on_path(os.getcwd()):
                module = importlib.import_module(module_name)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - the user's module may raise anything
        text = str(exc).splitlines()[0][:160] if str(exc) else ""
        raise InputError(
            spec, f"cannot import the estimator ({type(exc).__name__}{': ' + text if text else ''})"
        ) from None
    fn = getattr(module, attr, None)
    if fn is None:
        raise InputError(spec, f"{shown(module_name)} has no {shown(attr)}")
    if not callable(fn):
        raise InputError(spec, f"{shown(attr)} in {shown(module_name)} is not a function")
    return fn
