"""Deep merge and dotted keys (``data.mixture``) on plain-data trees: a study's ``train``
sections, an arm's overrides of them and the training config they resolve to."""

from __future__ import annotations

import copy


def merged(base: dict, over: dict) -> dict:
    """``over`` deep-merged onto a copy of ``base`` (mappings merge, anything else replaces)."""
    out = copy.deepcopy(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = merged(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def get_dotted(tree: dict, dotted: str):
    """The value at ``dotted`` (``data.mixture``), None where any part of the path is absent."""
    for part in dotted.split("."):
        tree = tree.get(part) if isinstance(tree, dict) else None
    return tree


def pop_dotted(tree: dict, dotted: str) -> None:
    """Remove the value at ``dotted`` where there is one."""
    *parents, last = dotted.split(".")
    for part in parents:
        tree = tree.get(part, {})
    tree.pop(last, None)
