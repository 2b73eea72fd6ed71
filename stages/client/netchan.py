"""The protocol-34 netchan, client side: sequencing and the reliable stream over UDP.

Pure state, no sockets: :meth:`Netchan.transmit` returns the datagram to send
and :meth:`Netchan.process` takes one received and returns its payload (or
None for a stale or duplicated packet), so loss and duplication are
testable without a network. The rules are id Software's (``net_chan.c``):

* every packet carries a sequence (bit 31: "holds the reliable message") and
  acknowledges the last sequence received (bit 31: the reliable toggle seen);
* one reliable message is in flight at a time; it is resent whenever the
  peer acknowledges a packet sent after it without flipping the toggle, and
  queued reliable bytes wait until it is acknowledged;
* a packet not newer than the last one received is dropped (stale or duplicated);
  skipped sequences are counted as ``dropped``, never waited for.
"""

from __future__ import annotations

import struct

from ..demo.netprotocol import (MAX_PACKETLEN, MAX_RELIABLE, NETCHAN_HEADER_SERVER, OOB_HEADER,
                                RELIABLE_BIT, SEQUENCE_MASK)

_HEADER = struct.Struct("<IIH")  # client -> server: sequence, ack, qport
_SERVER_HEADER = struct.Struct("<II")


class NetchanError(Exception):
    """The channel cannot go on (reliable overflow, an oversized packet)."""


def out_of_band(text: str) -> bytes:
    """A connectionless datagram: the -1 header and the text."""
    return OOB_HEADER + text.encode("latin-1")


class Netchan:
    """One client's channel to a server (see the module docstring)."""

    def __init__(self, qport: int) -> None:
        self.qport = qport & 0xFFFF
        self.outgoing_sequence = 1
        self.incoming_sequence = 0
        self.incoming_acknowledged = 0
        self.incoming_reliable_acknowledged = 0
        self.incoming_reliable_sequence = 0  # toggle of the peer's reliable last received
        self.reliable_sequence = 0  # toggle of our reliable message in flight
        self.last_reliable_sequence = 0  # sequence that last carried it
        self.reliable = b""  # the reliable message in flight (empty: none)
        self.pending = bytearray()  # reliable bytes queued behind it
        self.dropped = 0
        self.received = 0
        self.stale = 0

    # sending ------------------------------------------------------------------
    def queue_reliable(self, data: bytes) -> None:
        """Append to the reliable stream (sent, in order, once delivery is confirmed)."""
        if len(self.pending) + len(data) > MAX_RELIABLE:
            raise NetchanError(f"reliable stream overflow: {len(self.pending) + len(data)} bytes "
                               f"queued, at most {MAX_RELIABLE} (the server acknowledges nothing)")
        self.pending += data

    @property
    def waiting(self) -> bool:
        """Reliable bytes are in flight or queued."""
        return bool(self.reliable or self.pending)

    def _must_resend(self) -> bool:
        return (self.incoming_acknowledged > self.last_reliable_sequence
                and self.incoming_reliable_acknowledged != self.reliable_sequence)

    def transmit(self, unreliable: bytes = b"") -> bytes:
        """The next datagram: header, the reliable message when due, then ``unreliable``."""
        send_reliable = bool(self.reliable) and self._must_resend()
        if not self.reliable and self.pending:
            self.reliable = bytes(self.pending)
            self.pending.clear()
            self.reliable_sequence ^= 1
            send_reliable = True
        seq = self.outgoing_sequence & SEQUENCE_MASK
        ack = self.incoming_sequence & SEQUENCE_MASK
        head = _HEADER.pack(seq | (RELIABLE_BIT if send_reliable else 0),
                            ack | (RELIABLE_BIT if self.incoming_reliable_sequence else 0),
                            self.qport)
        self.outgoing_sequence += 1
        body = self.reliable if send_reliable else b""
        if send_reliable:
            self.last_reliable_sequence = self.outgoing_sequence
        if len(head) + len(body) + len(unreliable) > MAX_PACKETLEN:
            unreliable = b""  # as id's: the unreliable part is dumped, the reliable one kept
        return head + body + unreliable

    @property
    def next_sequence(self) -> int:
        """Sequence the next :meth:`transmit` writes (the move checksum is keyed by it)."""
        return self.outgoing_sequence & SEQUENCE_MASK

    # receiving ----------------------------------------------------------------
    def process(self, packet: bytes) -> bytes | None:
        """Payload of a server datagram, or None when it is stale, duplicated or a runt."""
        if len(packet) < NETCHAN_HEADER_SERVER:
            self.stale += 1
            return None
        if len(packet) > MAX_PACKETLEN:
            raise NetchanError(f"server packet of {len(packet)} bytes (protocol 34 sends at most "
                               f"{MAX_PACKETLEN})")
        seq, ack = _SERVER_HEADER.unpack_from(packet)
        reliable_message, reliable_ack = seq >> 31, ack >> 31
        seq &= SEQUENCE_MASK
        ack &= SEQUENCE_MASK
        if seq <= self.incoming_sequence:
            self.stale += 1
            return None
        self.dropped += seq - (self.incoming_sequence + 1)
        if reliable_ack == self.reliable_sequence:
            self.reliable = b""  # delivered
        self.incoming_sequence = seq
        self.incoming_acknowledged = ack
        self.incoming_reliable_acknowledged = reliable_ack
        if reliable_message:
            self.incoming_reliable_sequence ^= 1
        self.received += 1
        return packet[NETCHAN_HEADER_SERVER:]
