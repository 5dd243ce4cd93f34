"""Keep Rerun's usage analytics off unless the user opts in.

The Rerun viewer and the ``rerun`` command line read their analytics setting from
``$XDG_CONFIG_HOME/rerun/analytics.json``. Rather than touching the user's own configuration,
:func:`disable_rerun_analytics` writes a private configuration with analytics disabled into a
fresh temporary folder and points ``XDG_CONFIG_HOME`` of this process (and so of every viewer
or ``rerun`` command it starts) at it; the viewer's other state, kept under
``$XDG_DATA_HOME``, is left alone. The Python SDK itself sends nothing when it only writes or
streams a recording.
"""

from __future__ import annotations

import atexit
import json
import os
import shutil
import tempfile
from collections.abc import MutableMapping
from pathlib import Path

CONFIG_ENV = "XDG_CONFIG_HOME"
"""Where Rerun looks for ``rerun/analytics.json``."""


def write_disabled_config(root: Path) -> Path:
    """Write a Rerun analytics configuration with analytics disabled under ``root``.

    Returns the ``analytics.json`` path; ``root/config`` is meant to be ``XDG_CONFIG_HOME``.
    """
    config_file = root / "config" / "rerun" / "analytics.json"
    config_file.parent.mkdir(parents=True, exist_ok=True)
    config = {
        "analytics_enabled": False,
        "analytics_id": "0" * 32,
        "metadata": {},
        "config_file_path": str(config_file),
        "data_dir_path": str(root / "data" / "rerun" / "analytics"),
    }
    config_file.write_text(json.dumps(config), encoding="utf-8")
    return config_file


def disabled_env(root: Path, env: MutableMapping[str, str]) -> MutableMapping[str, str]:
    """Point ``env`` at a disabled configuration written under ``root``; return ``env``."""
    write_disabled_config(root)
    env[CONFIG_ENV] = str(root / "config")
    return env


def disable_rerun_analytics() -> Path:
    """Disable Rerun analytics for this process and its children; return the private folder.

    The folder is removed when the process exits.
    """
    root = Path(tempfile.mkdtemp(prefix="acs-viz-rerun-"))
    atexit.register(shutil.rmtree, root, ignore_errors=True)
    disabled_env(root, os.environ)
    return root
