"""The link session with the navigation controller: handshake, re-arm, heartbeat, sequence numbers.

A part of the pass (:class:`~teachrepeat.runtime.loop.PassLoop` composes it). The
handshake waits for the boot sentence, checks the link protocol and has the profile's
configuration acknowledged; the re-arm clears the firmware's latched faults. During the
pass the command is re-sent at the heartbeat rate, so that the firmware's command
timeout fires only when the host is really gone; every sentence the host sends takes
the next sequence number (``devices/link.py``).
"""

from __future__ import annotations

from teachrepeat.devices import link
from teachrepeat.errors import LinkError, StoppedError
from teachrepeat.profile import Profile
from teachrepeat.runtime.sensing import SensorHub


def firmware_config(profile: Profile, seq: int) -> link.Config:
    """The PTRCF the handshake sends: the profile's pot calibration and controller limits.

    Every value is one the firmware accepts (``config_valid`` in controller.h) whenever the profile
    loaded: the profile's ranges are declared within the firmware's (tests/unit/test_profile_ranges.py).
    """
    pot, c = profile.pot, profile.controller
    return link.Config(seq, pot.centre_count, pot.left_slope_deg_per_count, pot.right_slope_deg_per_count,
                       c.threshold_deg, c.min_switch_interval_ms, c.command_timeout_ms,
                       profile.rover.max_articulation_deg, c.swash_min_pct, c.swash_neutral_pct,
                       c.swash_max_pct, c.throttle_min_pct, c.throttle_max_pct)


class LinkSession:
    """The host's side of the link: what it sends the navigation controller, and when.

    Parameters
    ----------
    profile : the rover (``[controller]`` throttle settings, the configuration sent).
    hub : the sensor hub: its port is written to, its boot sentence, acknowledgements and
        telemetry are waited for (:meth:`SensorHub.wait`).
    heartbeat_hz : the rate the command is re-sent at during the pass, Hz.

    Attributes
    ----------
    seq : the sequence number of the last sentence sent.
    enabled : the drive is enabled (``enable=1`` and the run throttle in each command).
    next_heartbeat : loop time the next heartbeat is due, s (:meth:`start`).
    """

    def __init__(self, profile: Profile, hub: SensorHub, heartbeat_hz: float = 10.0) -> None:
        self.p = profile
        self.hub = hub
        self.heartbeat_period = 1.0 / heartbeat_hz
        self.next_heartbeat = 0.0
        self.seq = 0
        self.enabled = False

    def handshake(self, t: float) -> float:
        """Boot sentence, protocol version, the profile's configuration acknowledged, then :meth:`rearm`.

        Returns
        -------
        float
            The loop time the re-arm was acknowledged.

        Raises
        ------
        LinkError
            No boot sentence within 5 s, another protocol, the configuration not acknowledged or refused.
        """
        sen, checks = self.hub.sensors, self.hub.checks  # the hub's checklist: every start-up check reports there
        t = self.hub.wait(lambda: sen.boot is not None, 5.0, t)
        checks.report("boot", t >= 0, "boot sentence received" if t >= 0 else "no boot sentence", "within 5 s",
                      LinkError("no boot sentence from the navigation controller within 5 s: is it the right port, "
                                "running teachrepeat firmware at the right baud rate?"), fatal=True)
        boot = sen.boot
        checks.report("protocol", boot.protocol_version == link.PROTOCOL_VERSION,
                      f"firmware {boot.fw_major}.{boot.fw_minor}.{boot.fw_patch}, link protocol {boot.protocol_version}",
                      f"link protocol {link.PROTOCOL_VERSION}",
                      LinkError(f"navigation controller speaks link protocol {boot.protocol_version}, this host "
                                f"speaks {link.PROTOCOL_VERSION}: flash the firmware from this release"), fatal=True)
        self.seq += 1
        cfg_seq = self.seq
        sen.acks[cfg_seq] = None  # awaited
        self._send(firmware_config(self.p, cfg_seq))
        t2 = self.hub.wait(lambda: sen.acks[cfg_seq] is not None, 2.0, t)
        checks.report("configuration", t2 >= 0, "acknowledged" if t2 >= 0 else "no answer", "acknowledged within 2 s",
                      LinkError("the navigation controller did not acknowledge its configuration within 2 s"),
                      fatal=True)
        ack = sen.acks.pop(cfg_seq)
        checks.report("configuration", ack.accepted, "accepted" if ack.accepted else f"refused ({link.refusal(ack.code)})",
                      "accepted", LinkError("the navigation controller refused the profile's configuration "
                                            f"({link.refusal(ack.code)}; check [pot] and [controller])"))
        return self.rearm(t2)

    def rearm(self, t: float) -> float:
        """Clear the firmware's latched faults before moving off; refused while a cause is still there."""
        sen = self.hub.sensors
        # The only place the host clears the firmware's latched faults (an e-stop
        # press, a pot or encoder fault from before); refused while a cause is still there.
        self.seq += 1
        arm_seq = self.seq
        sen.acks[arm_seq] = None  # awaited
        self._send(link.Rearm(arm_seq))
        t3 = self.hub.wait(lambda: sen.acks[arm_seq] is not None, 2.0, t)
        self.hub.checks.report("re-arm", t3 >= 0, "acknowledged" if t3 >= 0 else "no answer", "answered within 2 s",
                           LinkError("the navigation controller did not answer the re-arm within 2 s"), fatal=True)
        ack = sen.acks.pop(arm_seq)
        tl = sen.telemetry
        held = link.fault_names(tl.faults) if tl else "a fault"
        self.hub.checks.report("re-arm", ack.accepted, "accepted" if ack.accepted else
                           f"refused ({link.refusal(ack.code)}): {held} present", "accepted",
                           StoppedError(f"the navigation controller will not re-arm ({link.refusal(ack.code)}): "
                                        f"{held} present; release the e-stop, check the pot and encoder wiring"))
        return t3

    def start(self, t: float) -> None:
        """The pass starts at ``t``: the first heartbeat is due at once."""
        self.next_heartbeat = t

    def heartbeat_due(self, t: float) -> bool:
        """The command is to be re-sent at ``t`` (the firmware drops to safe without it)."""
        return t + 1e-9 >= self.next_heartbeat

    def heartbeat(self, target_deg: float, swash_pct: float) -> None:
        """Send the command now and schedule the next heartbeat one period on."""
        self.send(target_deg, swash_pct)
        self.next_heartbeat += self.heartbeat_period

    def send(self, target_deg: float, swash_pct: float) -> None:
        """One PTRCM with the next sequence number: the run throttle and ``enable=1`` while :attr:`enabled`."""
        c = self.p.controller
        self.seq = (self.seq + 1) % 1_000_000
        self._send(link.Command(self.seq, target_deg, swash_pct,
                                c.throttle_run_pct if self.enabled else c.throttle_min_pct, int(self.enabled)))

    def _send(self, message) -> None:
        self.hub.rig.controller.write(link.encode(message))
