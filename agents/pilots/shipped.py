"""The trained policies shipped with the project: ``policies/best.json`` and its groups.

``policies/<scenario><N>-<algo>/policy.pt`` is the best checkpoint of each algorithm
(``acs-results`` copies it there, with ``origin.json`` naming its run); ``best.json`` names,
for each task (``wargame3``...), the group that flies it best.
"""

from __future__ import annotations

import json
from pathlib import Path

POLICY_DIRS = (Path(__file__).resolve().parents[2] / "policies", Path("policies"))
"""Where shipped policies are looked for: beside the package (a checkout), then in the
working directory (an installed package, the container image)."""


def best_group(task: str, folder: Path) -> str | None:
    """The group ``folder/best.json`` names for ``task`` (``wargame3``...), or ``None``."""
    try:
        return json.loads((folder / "best.json").read_text())[task]
    except (OSError, ValueError, KeyError):
        return None


def shipped_policy(scenario: str, agents: int) -> Path | None:
    """The best shipped checkpoint for ``scenario`` with ``agents`` UAVs, or ``None``."""
    for folder in POLICY_DIRS:
        group = best_group(f"{scenario}{agents}", folder)
        if group is not None and (folder / group / "policy.pt").exists():
            return folder / group / "policy.pt"
    return None
