"""Message signing, the vehicle's side: SETUP_SIGNING accepted or refused, and the links'
refusals announced without flooding them.

The frames are verified by the runner's codecs (``quadlink.mavlink.signing``); the vehicle
decides on key changes (PX4's policy, contract §14.3) and tells the runner through
``take_change``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from quadlink.mavlink.codec import MavlinkMessage
from sitl.autopilot.config import SEV_NOTICE, SEV_WARNING, SIGNING_NOTICE_PERIOD_S, SigningChange

if TYPE_CHECKING:
    from sitl.autopilot.vehicle import Vehicle


class SigningPolicy:
    """Key changes and refusal notices for one vehicle."""

    def __init__(self, vehicle: Vehicle) -> None:
        self.v = vehicle
        self._change: SigningChange | None = None
        self._rejected_announced = 0
        self._next_notice_s = 0.0

    def on_setup_signing(self, msg: MavlinkMessage, link: str) -> None:
        """Refused while armed; once a key is set, only a SETUP_SIGNING signed with it gets
        here (the codecs refuse an unsigned one)."""
        v = self.v
        if not v.targets_us(msg.target_system, msg.target_component):
            return
        if v.armed:
            v.statustext(SEV_WARNING, "Signing: key change refused while armed")
            return
        key = bytes(msg.secret_key)
        if not any(key):  # the all-zero key is public: it can only mean "off"
            self._change = SigningChange(None, 0)
            v.statustext(SEV_NOTICE, "Signing disabled")
        else:
            self._change = SigningChange(key, int(msg.initial_timestamp))
            v.statustext(SEV_NOTICE, "Signing key set: only signed commands accepted")

    def take_change(self) -> SigningChange | None:
        """The SETUP_SIGNING accepted since the last call, if any."""
        change, self._change = self._change, None
        return change

    def note_rejections(self, total: int) -> None:
        """The links' running count of frames refused by signing; new refusals are
        announced at most once per ``SIGNING_NOTICE_PERIOD_S``."""
        v = self.v
        new = total - self._rejected_announced
        if new > 0 and v.now_s >= self._next_notice_s:
            v.statustext(SEV_WARNING, f"Signing: rejected {new} unsigned/bad/replayed msgs")
            self._rejected_announced = total
            self._next_notice_s = v.now_s + SIGNING_NOTICE_PERIOD_S
