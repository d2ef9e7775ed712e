"""FreeCAD's function post-processors, looked up by API, not by FreeCAD version."""

from __future__ import annotations

import importlib

from .importers import WorkbenchInputError

__all__ = ["POSTS", "post_module"]

POSTS = ("linuxcnc", "fanuc", "grbl")


def post_module(name: str):
    """FreeCAD's function post-processor for ``name`` (a module with ``export``).

    Looked up by API, not by version: FreeCAD 1.1 made ``linuxcnc_post`` a class that needs
    a Job and moved the function post to ``linuxcnc_legacy_post``, so ``<name>_legacy_post``
    is tried first, then ``<name>_post``, in ``Path.Post.scripts`` (0.21+) and
    ``PathScripts.post`` (0.20); a module without a module-level ``export`` is skipped.
    """
    if name not in POSTS:
        raise WorkbenchInputError(f"post: expected one of {POSTS}, got {name!r}")
    for package in ("Path.Post.scripts", "PathScripts.post"):
        for module_name in (f"{name}_legacy_post", f"{name}_post"):
            try:
                module = importlib.import_module(f"{package}.{module_name}")
            except ImportError:
                continue
            if callable(getattr(module, "export", None)):
                return module
    raise WorkbenchInputError(
        f"post {name!r}: no function post ({name}_legacy_post or {name}_post with export()) "
        "in this FreeCAD"
    )
