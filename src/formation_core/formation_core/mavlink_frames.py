"""Read MAVLink 2 datagrams cheaply: skip the message ids a reader ignores, decode the rest.

Shared by ``mavlink_bridge`` (its links) and ``flight_sim`` (its vehicles), both on UDP.

A UDP datagram holds whole frames. :class:`DatagramReader` walks each datagram's MAVLink 2
frames by their headers (``0xFD``, payload length, incompatibility flags, ..., 24-bit message
id), so that:

- a frame whose message id is not ``wanted`` is skipped without being decoded or checked
  (counted in ``skipped``): a real autopilot streams many messages the bridge never reads
  (ArduPilot's ``SRn_*`` streams: RAW_IMU, VFR_HUD, ...), and nothing of a skipped frame is
  used, so there is nothing to trust;
- a wanted frame without arrays or strings, on a link without signing and itself unsigned, is
  checked (CRC with the message's CRC_EXTRA, pymavlink's own tables and CRC function) and
  unpacked here into pymavlink's message class, without pymavlink's byte-by-byte parser:
  the same message object and fields as ``MAVLink.decode`` gives;
- any other wanted frame (signed, on a signing link, with arrays or strings such as
  STATUSTEXT and PARAM_VALUE) goes to pymavlink's ``MAVLink.decode``, which checks the CRC and
  the signature as before.

:func:`send_plain` is the other way: one such message framed here (the bridge's setpoints and
the simulated vehicles' telemetry, thousands per second at a hundred vehicles), the same bytes
as pymavlink's ``send``; on a signing link, or where pymavlink switched the connection to
MAVLink 1, pymavlink's ``send``.

Malformed bytes come back as ``BAD_DATA`` messages, as :func:`formation_core.mavlink.
read_messages` returns them: a bad CRC, unknown incompatibility flags, a frame cut short at the
end of a datagram; a datagram that does not start with ``0xFD`` where a frame should (MAVLink
1, garbage) is handed from there to pymavlink's parser as before. Stream links (TCP, serial),
whose frames may span reads, keep :func:`formation_core.mavlink.read_messages`.
"""

import struct

from formation_core import mavlink as mav
from formation_core.mavlink import mavlink
from pymavlink.generator import mavcrc

MARKER_V2 = mavlink.PROTOCOL_MARKER_V2
HEADER_LEN = mavlink.HEADER_LEN_V2              # 10: marker to the message id
CHECKSUM_LEN = 2
SIGNATURE_LEN = mavlink.MAVLINK_SIGNATURE_BLOCK_LEN
SIGNED = mavlink.MAVLINK_IFLAG_SIGNED
_HEADER = struct.Struct('<BBBBBBBHB')
_CRC = mavcrc.mcrf4xx           # fastcrc's CRC-16/MCRF4XX where installed, else None


_CHECKSUM = struct.Struct('<H')


def _plain(msgtype):
    """(class, unpacker, CRC_EXTRA byte, field order or None) for a message of scalar fields
    only (no array, no char), else None (left to pymavlink's decode)."""
    if sum(msgtype.lengths) != len(msgtype.lengths) or any(
            c in msgtype.unpacker.format for c in 'cs'):
        return None
    order = list(msgtype.orders)
    return (msgtype, msgtype.unpacker, bytes((msgtype.crc_extra,)),
            None if order == list(range(len(order))) else order)


def _wire_order(msgtype):
    """Declared field index for each wire position (the inverse of ``orders``)."""
    inverse = [0] * len(msgtype.orders)
    for declared, wire in enumerate(msgtype.orders):
        inverse[wire] = declared
    return inverse


#: message id -> what :func:`_plain` says, for every message of the dialect it covers
PLAIN = {msgid: entry for msgid, entry in
         ((msgid, _plain(msgtype)) for msgid, msgtype in mavlink.mavlink_map.items())
         if entry is not None}


_WIRE = {msgid: _wire_order(mavlink.mavlink_map[msgid]) for msgid in PLAIN}


def send_plain(connection, msgid, values):
    """Send one message of scalar fields (an id of :data:`PLAIN`) on a pymavlink connection.

    The frame pymavlink's ``send`` would write (MAVLink 2, trailing zeros of the payload
    trimmed, the connection's sequence number, system and component), packed here; on a link
    that signs, with a send callback, or whose parser is not MAVLink 2, pymavlink's ``send``
    does it.

    Parameters
    ----------
    connection : pymavlink.mavutil.mavfile
    msgid : int
        The message id.
    values : sequence
        The fields in the order of pymavlink's ``<name>_send`` arguments (declared order).
    """
    parser = connection.mav
    entry = PLAIN[msgid]
    if _CRC is None or parser.signing.sign_outgoing or parser.send_callback is not None \
            or not isinstance(parser, mavlink.MAVLink):
        parser.send(entry[0](*values))
        return
    _, unpacker, extra, _ = entry
    payload = unpacker.pack(*[values[k] for k in _WIRE[msgid]])
    length = len(payload)
    while length > 1 and payload[length - 1] == 0:
        length -= 1
    frame = _HEADER.pack(MARKER_V2, length, 0, 0, parser.seq, parser.srcSystem,
                         parser.srcComponent, msgid & 0xFFFF, msgid >> 16) + payload[:length]
    frame += _CHECKSUM.pack(_CRC(frame[1:] + extra, 0xFFFF))
    connection.write(frame)
    parser.seq = (parser.seq + 1) % 256
    parser.total_packets_sent += 1
    parser.total_bytes_sent += len(frame)


def message_ids(names):
    """MAVLink message ids of message type names (``'HEARTBEAT'`` -> 0).

    Parameters
    ----------
    names : iterable of str
        Names as ``msg.get_type()`` gives them.

    Returns
    -------
    frozenset of int

    Raises
    ------
    ValueError
        For a name the dialect does not have.
    """
    ids = []
    for name in names:
        msgid = getattr(mavlink, f'MAVLINK_MSG_ID_{name}', None)
        if msgid is None:
            raise ValueError(f'unknown MAVLink message {name!r}')
        ids.append(msgid)
    return frozenset(ids)


class DatagramReader:
    """Reads a datagram connection's frames, skipping the ids not in ``wanted``.

    Parameters
    ----------
    wanted : iterable of int
        Message ids to decode; every other frame is skipped.

    Attributes
    ----------
    skipped : int
        Frames skipped so far (message id not wanted).
    """

    def __init__(self, wanted):
        self.wanted = frozenset(int(w) for w in wanted)
        self.skipped = 0

    def read(self, connection, limit=64):
        """Every wanted message waiting on a pymavlink UDP connection, without blocking.

        Parameters
        ----------
        connection : pymavlink.mavutil.mavudp
            Non-blocking, as :func:`formation_core.mavlink.open_connection` opens it.
        limit : int
            Most datagrams read in one call.

        Returns
        -------
        list of pymavlink messages (``BAD_DATA`` for malformed bytes)
        """
        messages = []
        parser = connection.mav
        for _ in range(limit):
            data = connection.recv(4096)
            if not data:
                break
            self.parse(parser, data, messages)
        return messages

    def parse(self, parser, data, out):
        """Append the wanted messages of one datagram ``data`` (bytes) to ``out``.

        Parameters
        ----------
        parser : pymavlink MAVLink
            The connection's parser (its signing state and ``decode``).
        data : bytes
            One datagram.
        out : list
        """
        fast = _CRC is not None and parser.signing.secret_key is None
        index, end = 0, len(data)
        while index < end:
            if data[index] != MARKER_V2:
                self._fallback(parser, data[index:], out)
                return
            if end - index < HEADER_LEN + CHECKSUM_LEN:
                self._bad(parser, data[index:], 'frame cut short at the end of a datagram', out)
                return
            length, flags = data[index + 1], data[index + 2]
            stop = index + HEADER_LEN + length + CHECKSUM_LEN + (SIGNATURE_LEN if flags & SIGNED
                                                                 else 0)
            if stop > end:
                self._bad(parser, data[index:], 'frame cut short at the end of a datagram', out)
                return
            msgid = data[index + 7] | data[index + 8] << 8 | data[index + 9] << 16
            frame, index = data[index:stop], stop
            if msgid not in self.wanted:
                self.skipped += 1
                continue
            if flags & ~SIGNED:
                self._bad(parser, frame, f'invalid incompat_flags 0x{flags:x}', out)
                continue
            plain = PLAIN.get(msgid) if fast and not flags & SIGNED else None
            if plain is None:
                try:
                    out.append(parser.decode(bytearray(frame)))
                except mavlink.MAVError as error:
                    self._bad(parser, frame, error.message, out)
                continue
            msgtype, unpacker, extra, order = plain
            body = HEADER_LEN + length
            crc = frame[body] | frame[body + 1] << 8
            if _CRC(frame[1:body] + extra, 0xFFFF) != crc:
                self._bad(parser, frame, f'invalid MAVLink CRC in msgID {msgid}', out)
                continue
            payload = frame[HEADER_LEN:body]
            size = unpacker.size
            if length < size:               # MAVLink 2 trims trailing zeros
                payload += bytes(size - length)
            values = unpacker.unpack(payload[:size])
            if order is not None:
                values = [values[k] for k in order]
            msg = msgtype(*values)
            _, _, _, compat, seq, sysid, compid, _, _ = _HEADER.unpack_from(frame)
            msg._signed = False
            msg._msgbuf = bytearray(frame)
            msg._payload = payload
            msg._crc = crc
            msg._header = mavlink.MAVLink_header(msgid, flags, compat, length, seq, sysid,
                                                 compid)
            out.append(msg)

    @staticmethod
    def _bad(parser, data, reason, out):
        parser.total_receive_errors += 1
        out.append(mavlink.MAVLink_bad_data(bytes(data), reason))

    @staticmethod
    def _fallback(parser, data, out):
        """Bytes that do not start a MAVLink 2 frame: pymavlink's parser, as before."""
        parsed = parser.parse_buffer(data)
        if parsed:
            out.extend(parsed)
        if parser.buf_len():
            out.append(mav._discard_partial(parser))
