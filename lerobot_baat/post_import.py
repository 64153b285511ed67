"""Patches applied to a module right after it is imported, whoever imports it and whenever.

`when_imported(name, patch)` calls `patch(module)` now if `name` is imported, else right after its import
(a finder on ``sys.meta_path`` that wraps the module's loader, and costs nothing until then). The plugin
uses it for fixes to its dependencies that must reach their own entry points (LeRobot's CLIs import them
after the plugin) without importing them early.
"""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
from collections.abc import Callable
from types import ModuleType

_PATCHES: dict[str, list[Callable[[ModuleType], None]]] = {}


class _PatchingLoader(importlib.abc.Loader):
    """A module's real loader, then its patches on the fresh module."""

    def __init__(self, loader, patches):
        self._loader = loader
        self._patches = patches

    def create_module(self, spec):
        return self._loader.create_module(spec)

    def exec_module(self, module):
        self._loader.exec_module(module)
        for patch in self._patches:
            patch(module)


class _PostImportPatcher(importlib.abc.MetaPathFinder):
    """Finds a patched module with the path finders and wraps its loader."""

    def find_spec(self, fullname, path, target=None):
        patches = _PATCHES.get(fullname)
        if not patches:
            return None
        spec = importlib.machinery.PathFinder.find_spec(fullname, path, target)
        if spec is None or spec.loader is None:
            return None
        spec.loader = _PatchingLoader(spec.loader, list(patches))
        return spec


def when_imported(name: str, patch: Callable[[ModuleType], None]) -> None:
    """`patch(module)` on module `name`: now if imported, else after its import. A patch given twice runs once."""
    if name in sys.modules:
        patch(sys.modules[name])
    patches = _PATCHES.setdefault(name, [])
    if patch not in patches:
        patches.append(patch)
    if not any(isinstance(f, _PostImportPatcher) for f in sys.meta_path):
        sys.meta_path.insert(0, _PostImportPatcher())
