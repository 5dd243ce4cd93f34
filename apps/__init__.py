"""Every command of the project, one module each, named after it (``acs-agent`` is
``agent.py``, ``acs-server`` is ``server.py``, ...), plus the process plumbing only the
commands need (weights link, per-sim feeds, command watch). The outermost layer: a command
may import any package of ours; no package imports a command.
"""
