"""The peers' section of ``docs/results.md``: TorchRL beside our learners.

Reads the :class:`~study.results_doc.RunRecord` of every peer run
(:mod:`study.peer_runs`: ``run.json`` names a ``library``) and, for comparison, our
runs of the same task with the same kind of budget; nothing here trains.
"""

from __future__ import annotations

from study.results_doc import HEADER, RunRecord, table_row

PEER_NAMES = {"torchrl-mappo": "TorchRL MAPPO", "torchrl-maddpg": "TorchRL MADDPG"}
"""How each peer algorithm is named in the document."""
OURS = (
    ("wargame3-maddpg-base-full-s0", "ours, MADDPG, reproduction settings, 30 min, seed 0"),
    ("wargame3-mardpg-s0-continued", "ours, fast-MARDPG, 30 min, seed 0"),
    ("wargame3-maddpg-s0", "ours, MADDPG, Table-1 run, 12 min, seed 0"),
    ("wargame3-maddpg-shield-full-s2", "ours, MADDPG with the radar shield (version 1), "
                                       "30 min, seed 2"),
    ("wargame3-maddpg-shield2-full-s0", "ours, MADDPG with the radar shield (version 2), "
                                        "30 min, seed 0"),
    ("wargame3-maddpg-shield2-home1000-full-s0", "ours, MADDPG with the radar shield "
                                                 "(version 2) and 1 km of homing, 30 min, seed 0"),
)
"""Our runs the peers are set beside: (run name, row label); rows not recorded are left out."""
STEPS_SAID = (("frames", "env steps"), ("transitions", "env steps (transitions of all worlds)"),
              ("iterations", "iterations"), ("updates", "updates"))
"""Progress keys said of a run's budget: a peer's ``frames`` and our ``transitions`` both count
steps of one world (a peer has one, ours 32)."""


def is_peer(record: RunRecord) -> bool:
    """Whether ``record`` is a peer library's run."""
    return bool(record.run.get("library"))


def _budget(record: RunRecord) -> str:
    """What the run did in its budget, from its last progress line."""
    last = record.progress[-1] if record.progress else {}
    said = [f"{last[key]:,} {word}" for key, word in STEPS_SAID
            if isinstance(last.get(key), int)]
    return ", ".join(said) or "—"


def peers_parts(records: list[RunRecord]) -> list[str]:
    """The section: one row per peer run and per recorded run of :data:`OURS`, then what each
    peer run did in its budget; empty when no peer run is recorded."""
    peers = sorted((r for r in records if is_peer(r)), key=lambda r: (r.run["algo"],
                                                                       r.run["seed"]))
    if not peers:
        return []
    by_name = {r.name: r for r in records}
    rows = [table_row(f"{PEER_NAMES.get(r.run['algo'], r.run['algo'])}, seed {r.run['seed']}", r)
            for r in peers]
    rows += [table_row(label, by_name[name]) for name, label in OURS if name in by_name]
    ours = [by_name[name] for name, _ in OURS if name in by_name]
    budget = [f"- `{r.name}`: {_budget(r)} in {r.run['train_wall_s'] / 60:.1f} min"
              for r in (*peers, *ours)]
    return ["## Peers: TorchRL on our PettingZoo env",
            "TorchRL 0.15's own MAPPO and MADDPG, trained through our PettingZoo `ParallelEnv` "
            "unchanged (`study/peers`, docs/peers.md) for the same wall clock as our runs, "
            "then flown by `acs-demo` as an exported actor over the same 1000 evaluation "
            "episodes (32 worlds, layout seed 12345).",
            "\n".join([HEADER, *rows]), "What each run did in its budget:",
            "\n".join(budget)]
