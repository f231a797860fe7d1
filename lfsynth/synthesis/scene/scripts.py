"""Scene scripts: files defining ``build(**params) -> Scene``, by name from ``scenes/`` or by path.

Parameters are the keyword arguments of ``build`` with their defaults; ``--set key=value``
overrides them, the text converted to the type of the default. Every failure (unknown scene,
script that raises, unknown or ill-typed parameter) becomes an
:class:`~lfsynth.core.errors.InputError` naming the script.
"""

from __future__ import annotations

import ast
import importlib.util
import inspect
import os
from pathlib import Path
from types import ModuleType

from lfsynth.core.errors import InputError
from lfsynth.synthesis.scene.model import Scene


def scenes_dir() -> Path:
    """The folder of the bundled scene scripts (the ``lfsynth.scenes`` package, the layer above:
    its scripts are found as files and loaded like a user's, never imported from here)."""
    return Path(importlib.util.find_spec("lfsynth.scenes").origin).resolve().parent


def summary(doc: str | None) -> str:
    """The first paragraph of a docstring as one line (the scene's description): the first line
    where it fits, lines wrapped at 100 columns joined by one space."""
    paragraph = (doc or "").strip().split("\n\n")[0]
    return " ".join(line.strip() for line in paragraph.splitlines())


def list_scenes() -> dict[str, str]:
    """``{name: first docstring line}`` of the bundled scene scripts, in name order."""
    return {name: doc for name, (_, doc) in scene_index().items()}


def scene_index() -> dict[str, tuple[str, str]]:
    """``{name: (category, first docstring line)}`` of the bundled scene scripts, read without
    running them (``CATEGORY = "..."`` at module level)."""
    out = {}
    for path in sorted(scenes_dir().glob("*.py")):
        if path.name.startswith("_"):
            continue
        try:
            tree = ast.parse(path.read_text(encoding="utf-8"))
        except SyntaxError:
            out[path.stem] = ("", "(syntax error)")
            continue
        doc = (ast.get_docstring(tree) or "").strip()
        category = ""
        for node in tree.body:
            if isinstance(node, ast.Assign) and any(
                isinstance(t, ast.Name) and t.id == "CATEGORY" for t in node.targets
            ):
                if isinstance(node.value, ast.Constant) and isinstance(node.value.value, str):
                    category = node.value.value
        out[path.stem] = (category, summary(doc))
    return out


def scene_path(scene: str) -> Path:
    """The script file of a scene name (bundled) or path; InputError when there is none."""
    if scene.endswith(".py") or os.sep in scene or "/" in scene:
        path = Path(scene)
        if not path.is_file():
            raise InputError(scene, "scene script not found")
        if path.suffix != ".py":
            raise InputError(
                scene, "not a scene script (a Python file ending in .py, or a .blend file)"
            )
        return path
    path = scenes_dir() / f"{scene}.py"
    if scene.startswith("_") or not path.is_file():
        raise InputError(scene, f"unknown scene; available: {', '.join(list_scenes()) or 'none'}")
    return path


def load_module(path: Path) -> ModuleType:
    """Import a scene script as a module (not registered in sys.modules).

    A scene script is Python: importing it runs its code with the user's rights (docs/rendering.md).
    """
    spec = importlib.util.spec_from_file_location(f"lfsynth_scene_{path.stem}", path)
    if spec is None or spec.loader is None:
        raise InputError(path, "not a Python scene script")
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001 - a user's script may raise anything
        raise InputError(
            path, f"scene script failed to load: {type(exc).__name__}: {exc}"
        ) from None
    if not callable(getattr(module, "build", None)):
        raise InputError(path, "scene script defines no build(**params) function")
    return module


def parameters(module: ModuleType) -> dict:
    """``{name: default}`` of a script's ``build`` keyword parameters."""
    sig = inspect.signature(module.build)
    return {
        n: p.default for n, p in sig.parameters.items() if p.default is not inspect.Parameter.empty
    }


def parse_assignments(items: list[str], source: str = "--set") -> dict[str, str]:
    """``["k=v", ...]`` → ``{k: "v"}``; InputError for an item without ``=``."""
    out = {}
    for item in items or ():
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise InputError(source, f"expected key=value, got {item!r}")
        out[key.strip()] = value.strip()
    return out


def convert(text: str, default):
    """A ``--set`` value converted to the type of the parameter's default."""
    if isinstance(default, str):
        return text
    if isinstance(default, bool):
        if text.lower() in ("1", "true", "yes", "on"):
            return True
        if text.lower() in ("0", "false", "no", "off"):
            return False
        raise ValueError(f"expected true/false, got {text!r}")
    if isinstance(default, int):
        return int(text)
    if isinstance(default, float):
        return float(text)
    value = ast.literal_eval(text)
    if isinstance(default, (tuple, list)) and not isinstance(value, (tuple, list)):
        raise ValueError(f"expected a tuple like {default!r}, got {text!r}")
    return type(default)(value) if isinstance(default, (tuple, list)) else value


def build_scene(scene: str, overrides: dict[str, str] | None = None) -> Scene:
    """Build a scene from a name or path with ``--set`` style text overrides."""
    path = scene_path(scene)
    module = load_module(path)
    defaults = parameters(module)
    params = dict(defaults)
    for key, text in (overrides or {}).items():
        if key not in defaults:
            raise InputError(
                path, f"unknown parameter {key!r}; parameters: {', '.join(defaults) or 'none'}"
            )
        try:
            params[key] = convert(text, defaults[key])
        except (ValueError, SyntaxError) as exc:
            raise InputError(path, f"parameter {key}={text!r}: {exc}") from None
    try:
        result = module.build(**params)
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise InputError(path, f"build() raised {type(exc).__name__}: {exc}") from None
    if not isinstance(result, Scene):
        raise InputError(
            path,
            f"build() returned {type(result).__name__}, expected lfsynth.synthesis.scene.Scene",
        )
    if not result.objects:
        raise InputError(path, "build() returned a scene without objects")
    result.params = {k: (list(v) if isinstance(v, tuple) else v) for k, v in params.items()}
    result.script = str(path.resolve())
    return result


def rebuild(script: str, params: dict) -> Scene:
    """The scene ``build_scene`` made from ``script`` with these (typed) ``params`` (on a
    worker)."""
    path = Path(script)
    module = load_module(path)
    defaults = parameters(module)
    typed = {
        k: (tuple(v) if isinstance(defaults.get(k), tuple) and isinstance(v, list) else v)
        for k, v in params.items()
    }
    scene = module.build(**typed)
    scene.params, scene.script = dict(params), str(path)
    return scene


#: Deprecated alias (lfsynth 0.1): :func:`scene_path`.
resolve = scene_path
