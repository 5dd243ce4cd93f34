"""The learning library: learners (MADDPG, fast-MARDPG) behind one protocol, their networks,
replay buffers, hyperparameters, checkpoints, and transitions rebuilt from frames.

The protocol is :mod:`agents.learn.learner`; :mod:`agents.learn.registry` names the learners
(``maddpg``: :mod:`agents.learn.maddpg`, ``mardpg``: :mod:`agents.learn.mardpg`), which share
:mod:`agents.learn.base`, the update rules of :mod:`agents.learn.updates` (per agent) and
:mod:`agents.learn.batched_updates` (all agents at once, on the batched networks of
:mod:`agents.learn.batched`).

Nothing here opens a Zenoh session or starts a process; ``apps`` does.
"""
