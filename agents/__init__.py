"""Learning, acting and measuring at run time, all through the gateway's wire protocol (never
the engine).

- ``agents.learn``: the learning library (learner protocol and registry, MADDPG, fast-MARDPG,
  networks, replay, hyperparameters, checkpoints, transitions rebuilt from frames).
- ``agents.pilots``: turning a frame into a command (learned, scripted, planner, shipped
  policies, and the flight rules that may fly around them: radar shield, terminal homing).
- ``agents.evaluation``: the Table-1 episode metrics the evaluator computes from frames.
- ``agents.viz``: the Rerun visualiser behind ``acs-viz`` and ``acs-replay``.
- ``agents.dis``: IEEE 1278.1 DIS entity state PDUs for ``acs-dis``.

The commands that run these are in the top-level ``apps`` package; the research around them
(reproduction, ablations, results page) in ``study``. Imports follow the roles
(``tests/test_layering.py`` checks them): nothing here imports ``apps``, ``study``, ``bench``
or ``sim_server``.
"""
