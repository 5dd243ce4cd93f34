"""What the server makes of an agent's commands: the agent fails loudly instead of flying blind.

The server answers a refused command on ``acs/<sim>/error`` (naming the agent, the code and the
reason) and says nothing about an accepted one. :class:`CommandWatch` reads those errors for
one agent and keeps count:

- A command refused for a reason about its content (``bad_value``, ``unknown_uav``, ...,
  anything but a tick mismatch) while its tick is still the server's is sent again at once: a
  lockstep server waits for a valid command, so the agent learns in milliseconds, not after
  an idle timeout, that it cannot fly this server.
- After :data:`MAX_REFUSALS` refused commands in a row (by default) it raises
  :class:`CommandsRefusedError` with the server's last reason, and the agent exits 1.
- :func:`check_finite` refuses to send a non-finite action at all: a policy that outputs NaN
  is a failure of the policy (:class:`NonFiniteActionError`), not a stream of refusals.

A command counts as accepted once a newer frame has arrived without a refusal of it. Only
refusals of commands this agent sent count: the client names its session in each command's
source info and the server echoes it as the refusal's ``sender``; a refusal with another
sender (or none) came from another process publishing on this agent's key (junk, a 10 MB
payload, stale commands); it is logged (at most once a second), never counted.
"""

from __future__ import annotations

import logging
import time

import numpy as np

from acs_bridge.client import NOTICE_CODES, Client

log = logging.getLogger("acs.agent")

MAX_REFUSALS = 10
"""Refused commands in a row after which the agent gives up (``--max-refusals``)."""

TICK_CODES = frozenset({"stale_tick", "future_tick"})
"""Refusal codes about a command's tick: sending it again cannot help; the next frame will."""

NO_RESEND_CODES = TICK_CODES | {"owner_conflict"}
"""Refusal codes that sending the same command again cannot cure (another agent owns the
UAVs until its lease runs out: docs/protocol.md, section 6.5)."""


class CommandsRefusedError(RuntimeError):
    """The server refused too many of this agent's commands in a row."""


class NonFiniteActionError(RuntimeError):
    """The policy produced NaN or infinite speeds or directions."""


def check_finite(velocity: np.ndarray, direction: np.ndarray, tick: int,
                 uavs: tuple[str, ...]) -> None:
    """Raise :class:`NonFiniteActionError` naming the first UAV (and world) whose speed or
    direction for ``tick`` is NaN or infinite."""
    for name, values in (("speed", np.asarray(velocity)), ("direction", np.asarray(direction))):
        bad = ~np.isfinite(values)
        if bad.any():
            world, col = (int(i) for i in np.argwhere(bad)[0][:2])
            raise NonFiniteActionError(
                f"the policy produced a non-finite {name} ({values[world, col]}) for "
                f"{uavs[col]} in world {world} at tick {tick}: its weights are broken (NaN) "
                "or its input is out of range; nothing was sent")


class CommandWatch:
    """Counts the server's refusals of one agent's commands (see the module doc)."""

    def __init__(self, client: Client, max_refusals: int = MAX_REFUSALS) -> None:
        if max_refusals < 1:
            raise ValueError(f"max_refusals must be at least 1, got {max_refusals}")
        self.client, self.max_refusals = client, max_refusals
        self.accepted = 0
        """Commands known to be accepted."""
        self.refused = 0
        """Commands refused in all."""
        self.streak = 0
        """Commands refused in a row."""
        self.last_refusal = ""
        """``code: reason`` of the latest refusal."""
        self.foreign = 0
        """Refusals on this agent's key of commands it did not send."""
        self._sent: tuple[int, np.ndarray, np.ndarray] | None = None
        self._refused_tick: int | None = None
        self._foreign_logged = 0.0

    def sent(self, tick: int, velocity: np.ndarray, direction: np.ndarray) -> None:
        """Note the command just sent for ``tick`` (after :meth:`new_frame` judged the last)."""
        self._sent = (tick, velocity, direction)

    def _ours(self, error: dict) -> bool:
        """Whether ``error`` refuses a command this agent sent (:meth:`Client.sent_by_us`);
        logs (once a second) and counts the others on its key."""
        if self.client.sent_by_us(error):
            return True
        self.foreign += 1
        now = time.monotonic()
        if now - self._foreign_logged >= 1.0:
            self._foreign_logged = now
            log.warning("another process publishes on this agent's key: the server refused "
                        "%d commands it did not send (last: %s: %s); not counted against it",
                        self.foreign, error["code"], error["reason"])
        return False

    def new_frame(self) -> None:
        """A newer frame arrived: the last command sent counts as accepted unless refused."""
        self.poll(resend=False)
        if self._sent is not None and self._refused_tick != self._sent[0]:
            self.accepted += 1
            self.streak = 0
        self._sent, self._refused_tick = None, None

    def poll(self, resend: bool = True) -> None:
        """Read this agent's refusals; send a command refused for its content again (with
        ``resend``); raise :class:`CommandsRefusedError` after too many in a row."""
        for error in self.client.errors():
            if error.get("agent") != self.client.agent or error["code"] in NOTICE_CODES:
                continue
            if not self._ours(error):
                continue
            self.refused += 1
            self.streak += 1
            self.last_refusal = f"{error['code']}: {error['reason']}"
            log.warning("command for tick %s refused: %s", error.get("command_tick"),
                        self.last_refusal)
            if self.streak >= self.max_refusals:
                raise CommandsRefusedError(
                    f"the server refused {self.streak} commands in a row "
                    f"({self.accepted} accepted before); last: {self.last_refusal}")
            if self._sent is not None and error.get("command_tick") == self._sent[0]:
                self._refused_tick = self._sent[0]
                if resend and error["code"] not in NO_RESEND_CODES:
                    tick, velocity, direction = self._sent
                    self.client.send(velocity, direction, tick=tick)

    def finish(self) -> None:
        """At the end of flying: raise :class:`CommandsRefusedError` if commands were refused
        and none was ever accepted."""
        self.poll(resend=False)
        if self.refused and not self.accepted:
            raise CommandsRefusedError(f"the server refused all {self.refused} commands "
                                       f"sent; last: {self.last_refusal}")
