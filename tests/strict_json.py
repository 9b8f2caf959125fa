"""Strict JSON for the tests: what a strict parser (no NaN, Infinity or -Infinity) accepts."""

import json
from pathlib import Path


def _refuse(name):
    raise ValueError(f"{name} is not JSON (a strict parser refuses it)")


def strict_loads(text: str):
    """``json.loads`` that refuses ``NaN``, ``Infinity`` and ``-Infinity``."""
    return json.loads(text, parse_constant=_refuse)


def strict_load_all(folder) -> dict:
    """Every ``*.json`` under ``folder`` (recursively), parsed strictly: relative path -> object."""
    folder = Path(folder)
    found = {str(p.relative_to(folder)): strict_loads(p.read_text(encoding="utf-8"))
             for p in sorted(folder.rglob("*.json"))}
    assert found, f"no JSON file under {folder}"
    return found
