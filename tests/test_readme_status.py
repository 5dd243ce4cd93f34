"""The README's table of learned policies flown alone says what results/ holds: each row's
seeds, mean success, steps, arrivals and unseen-layout success are those of the recorded runs."""

from __future__ import annotations

from pathlib import Path

from study.learned_doc import is_alone, means
from study.results_doc import load_records

ROOT = Path(__file__).resolve().parents[1]
TASKS = {"wargame, 3 UAVs": ("wargame", 3), "wargame, 4 UAVs": ("wargame", 4),
         "spread, 3 UAVs": ("spread", 3), "wargame_po, 3 UAVs": ("wargame_po", 3)}
LEARNERS = {"fast-MARDPG": "mardpg", "MADDPG": "maddpg"}


def status_rows() -> list[list[str]]:
    """The cells of every row of the README's learned-only table."""
    text = (ROOT / "README.md").read_text()
    block = text[text.index("**Learned policies flown alone**"):text.index("**The main job**")]
    return [[c.strip() for c in line.strip().strip("|").split("|")]
            for line in block.splitlines()
            if line.strip().startswith("|") and line.split("|")[1].strip() in TASKS]


def test_the_readme_learned_table_matches_the_recorded_runs() -> None:
    alone = [r for r in load_records(ROOT / "results") if is_alone(r)]
    rows = status_rows()
    assert len(rows) >= 4, rows
    for task, learner, _, seeds, success, steps, arrivals, *_rest in rows:
        scenario, agents = TASKS[task]
        members = [r for r in alone if r.key == (scenario, agents, LEARNERS[learner])]
        assert members, f"README row {task} {learner}: no recorded run"
        figures = means(members)
        assert seeds == str(len(members)), (task, learner, seeds)
        assert success.startswith(f"{figures['success_rate'][0]:.1%}".replace("%", " %")), \
            (task, learner, success, figures["success_rate"])
        assert steps == f"{figures['steps_per_episode'][0]:.1f}", (task, learner, steps)
        assert arrivals == f"{figures['arrivals_per_episode'][0]:.2f}", (task, learner)
        unseen = _rest[1]
        assert unseen == f"{figures['unseen_success_rate'][0]:.1%}".replace("%", " %"), \
            (task, learner, unseen)
