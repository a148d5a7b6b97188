"""The bridge's fast uplink: a one-frame datagram's JSON from its values, no message object.

On the bridge's uplink a telemetry datagram cost ~14 us of CPU, most of it making a
pymavlink object (5 us: header object, two buffer copies, the constructor) that was read
once, to write its JSON. For the common case, a datagram that is exactly one unsigned
MAVLink 2 frame of a known id, ``codec.MavlinkCodec.decode_values`` checks the frame
(marker, length, flags, CRC with CRC_EXTRA) and counts it as ``decode`` would, and a
writer generated per message id (``json_out.build_values_writer``) writes the JSON
straight from the unpacked values.

A message id takes this path only once one of its frames, decoded the general way, wrote
the same bytes both ways (``learn``); an id whose writer differs stays on the general
path for good. Anything else (signed frames, MAVLink 1, several frames in a datagram, a
bad CRC, an unknown id, HEARTBEAT, which the vehicle tracker reads) goes the general way,
so errors are found and counted exactly as before. Pure: no sockets, no Zenoh.
"""

from __future__ import annotations

from typing import Any

from quadlink.bridge.json_out import ValuesWriter, build_values_writer
from quadlink.bridge.keys import JsonMapper, MavlinkMessage, mavlink2
from quadlink.mavlink.codec import SingleFrameFields

#: Ids the bridge needs as message objects: the vehicle tracker reads HEARTBEAT's fields.
OBJECT_IDS = frozenset({mavlink2.MAVLINK_MSG_ID_HEARTBEAT})


FrameValues = tuple[int, int, int, int, tuple[Any, ...]]
"""One frame as ``MavlinkCodec.decode_values`` read it: (message id, system id, component
id, sequence, the payload's values in wire order). A plain tuple (a named one cost more
than writing the JSON); a link's message objects are never of type ``tuple``."""


class FrameJson:
    """Per message id, the frame checker the link reads values with and the JSON writer."""

    def __init__(self, mapper: JsonMapper) -> None:
        self._mapper = mapper
        self.fields: dict[int, SingleFrameFields] = {}
        """Ids whose frames the link returns as ``FrameValues`` (each checked by ``learn``)."""
        self.writers: dict[int, tuple[ValuesWriter, str]] = {}
        """Per id in ``fields``: (its writer, the message name). ``writer(values, sysid,
        compid, seq).encode()`` is ``JsonMapper.dumps`` of the message pymavlink decodes
        from that frame."""
        self._decided: set[int] = set()

    def dumps(self, item: FrameValues) -> bytes:
        """``JsonMapper.dumps`` of the message pymavlink decodes from ``item``'s frame."""
        msg_id, sysid, compid, seq, values = item
        return self.writers[msg_id][0](values, sysid, compid, seq).encode()

    def learn(self, msg: MavlinkMessage) -> None:
        """Decide, on the first checkable frame of ``msg``'s id, whether that id takes the
        fast path: if writing ``msg``'s frame from its values gives ``JsonMapper.dumps(msg)``
        byte for byte. A frame that says nothing (signed, MAVLink 1, hand-built) decides
        nothing; cheap for an id already decided (every general-path message calls it)."""
        msg_id = msg.get_msgId()
        if msg_id in self._decided:
            return
        cls = type(msg)
        if msg_id in OBJECT_IDS or getattr(cls, "id", None) != msg_id:
            self._decided.add(msg_id)
            return
        try:
            frame = bytes(msg.get_msgbuf())
        except (AttributeError, TypeError):
            return  # built by hand: no frame to check against
        fields = SingleFrameFields(cls)
        found = fields.values(frame)
        if found is None:
            return  # not an unsigned MAVLink 2 frame (or trimmed oddly): a later one decides
        self._decided.add(msg_id)
        spec = self._mapper.field_specs(cls)
        writer = None if spec is None else build_values_writer(
            cls, spec, self._mapper.enum_names)  # fmt: skip
        if writer is None or not fields.enabled:
            return
        sysid, compid, values = found
        if writer(values, sysid, compid, frame[4]).encode() == self._mapper.dumps(msg):
            self.writers[msg_id] = (writer, cls.msgname)
            self.fields[msg_id] = fields
