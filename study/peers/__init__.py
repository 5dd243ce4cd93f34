"""Peers: well-kept external libraries trained on our PettingZoo env, unchanged.

- ``study.peers.torchrl_train``: the script, TorchRL's MAPPO or MADDPG for a wall clock;
- ``study.peers.recipes``: the two learners as TorchRL's multi-agent tutorials build them;
- ``study.peers.env``: our env over Zenoh on a one-world server, as TorchRL takes it;
- ``study.peers.export``: the trained actor as a TorchScript file our agent flies
  (``agents.pilots.external``), so the evaluation is the one our learners get.

TorchRL is an optional extra (``pip install -e '.[peers]'``); only the script needs it, and
flying an exported actor needs torch alone. docs/peers.md tells the whole story.
"""
