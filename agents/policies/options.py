"""A learned policy as its hyperparameters fly it: demonstrations, decision interval, shield.

:func:`with_options` is what ``acs-agent`` applies to every checkpoint or ``weights``
message it flies; anything else that flies a checkpoint (``agents.study.episode_pictures``)
calls it too, so a policy is flown the same way everywhere.
"""

from __future__ import annotations

from acs_bridge.engine import EngineInfo
from agents.policies.decisions import FramePolicy, HeldCommands
from agents.policies.demonstrations import DemonstrationMix
from agents.policies.learned import LearnedPolicy
from agents.policies.shield import RadarShield


def with_options(policy: LearnedPolicy, info: EngineInfo, train: bool) -> FramePolicy:
    """``policy`` as its hyperparameters fly it: with the planner on the demonstration worlds
    when training (``demo_worlds``), its headings shielded from the radars
    (``shield_margin_m``), and holding commands between decisions (``action_repeat``);
    ``policy`` itself when no option is set."""
    hp = policy.learner.hparams
    flying: FramePolicy = policy
    if train and hp.demo_worlds > 0:
        flying = DemonstrationMix(policy, info, hp.demo_worlds)
    if hp.action_repeat > 1:
        flying = HeldCommands(flying, hp.action_repeat)
    if hp.shield_margin_m > 0:   # outermost: every tick's command is shielded, held or not
        flying = RadarShield(flying, hp.shield_margin_m, info.v_min)
    return flying
