"""ACSLOCKSTEP: a BlueSky plugin of ours that steps BlueSky in lockstep with the gateway.

This file runs **inside BlueSky's sim node**, never in the gateway: the launcher
(:mod:`sim_server.engines.bluesky_process`) copies it to ``<workdir>/plugins/acslockstep.py``,
where BlueSky's plugin system finds it, and the settings file it writes enables it
(``enabled_plugins = ['acslockstep']``). It imports nothing of ours.

BlueSky has no "advance exactly this long, then answer" command (its FF runs on, and
``FF`` + ``SCHEDULE HOLD`` costs about 200 ms a step), so the plugin adds one, as a network
topic of BlueSky's own protocol. A client sends, directed to the sim node,

    topic ``ACSSTEP``: {"seq": int, "commands": [str], "advance": float, "after": [str]}

and the plugin, in the node's main loop: stacks ``commands`` (ordinary BlueSky stack
commands: ``CRE``, ``DEL``, ``HDG``, ``SPD``, ...) and processes them at once (their echoes,
errors included, go to the sender as ``ECHO`` messages, as any stack command's do); runs the
simulation ``advance`` seconds of sim time, one ``simdt`` step after another, as fast as it
can; holds; stacks and processes ``after``; and replies to the sender

    topic ``ACSSTATE``: {"seq", "simt", "simdt", "id": [str], "lat", "lon", "alt", "gs", "trk",
                         "tas", "cas", "type", "vmin", "vmax"}   (lists; deg, m, m/s)

with every aircraft's state. The node is left in HOLD with a large time multiplier, so its
main loop polls the network about every millisecond until the next step.
"""

import bluesky as bs
from bluesky.core import simtime
from bluesky.network import context as ctx
from bluesky.network.subscriber import subscriber
from bluesky.stack import simstack

POLL_DTMULT = 1000.0
"""Time multiplier while held: the idle main loop sleeps ``simdt / POLL_DTMULT`` a turn."""


def init_plugin():
    """Register the plugin with BlueSky (a sim plugin with no timed functions)."""
    config = {"plugin_name": "ACSLOCKSTEP", "plugin_type": "sim"}
    bs.sim.set_dtmult(POLL_DTMULT)  # answer the first message within a millisecond
    simtime.setdt(bs.settings.simdt)  # the clock took BlueSky's default dt when imported
    return config


def _run(commands, sender):
    """Stack ``commands`` as if ``sender`` had sent them and process them now."""
    if commands:
        bs.stack.stack(*commands, sender_id=sender)
        simstack.process()


def _floats(values):
    return [float(v) for v in values]


@subscriber(topic="ACSSTEP", broadcast=False)
def acs_step(seq, commands=(), advance=0.0, after=()):
    """Apply ``commands``, advance ``advance`` s of sim time, apply ``after``, reply."""
    sender = ctx.sender_id
    _run(list(commands), sender)
    if advance > 0:
        target = bs.sim.simt + float(advance)
        bs.sim.state = bs.OP
        while bs.sim.simt < target - 1e-6:
            bs.sim.step()
    _run(list(after), sender)
    # held between requests: BlueSky would otherwise start running in real time as soon as
    # it has traffic (INIT -> OP), and op() would reset the time multiplier
    bs.sim.set_dtmult(POLL_DTMULT)
    bs.sim.hold()
    traf = bs.traf
    state = {"seq": seq, "simt": float(bs.sim.simt), "simdt": float(bs.sim.simdt),
             "id": list(traf.id), "lat": _floats(traf.lat), "lon": _floats(traf.lon),
             "alt": _floats(traf.alt), "gs": _floats(traf.gs), "trk": _floats(traf.trk),
             "tas": _floats(traf.tas), "cas": _floats(traf.cas), "type": list(traf.type),
             "vmin": _floats(traf.perf.vmin), "vmax": _floats(traf.perf.vmax)}
    bs.net.send("ACSSTATE", state, to_group=sender)
