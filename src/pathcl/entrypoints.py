"""Dotted entry points, ``"package.module"`` or ``"package.module:attribute"``: the one reader of them.

The registry's fields, sweep run functions and policy factories name code by such strings so that nothing heavy is
imported until a command uses it (Gymnasium's ``entry_point`` convention). This module imports nothing of pathcl:
any layer may use it.
"""

from __future__ import annotations

import importlib
from typing import Any

__all__ = ["resolve"]


def resolve(path: str, *, attribute: bool = False) -> Any:
    """``"package.module"`` -> the module; ``"package.module:attr"`` -> the attribute (imported now).

    The one reader of pathcl's dotted entry points (the registry's fields, sweep run functions, policy factories).
    ``attribute=True``: the path must name an attribute (ValueError otherwise). Import failures propagate as
    ``ImportError`` (``ModuleNotFoundError`` names the missing package) and a missing attribute as
    ``AttributeError``: callers add their own context."""
    if not isinstance(path, str) or not path.partition(":")[0]:
        raise ValueError(f'an entry point is "package.module" or "package.module:attribute", got {path!r}')
    module, _, attr = path.partition(":")
    if attribute and not attr:
        raise ValueError(f'expected "package.module:attribute", got {path!r}')
    mod = importlib.import_module(module)
    return getattr(mod, attr) if attr else mod
