"""Message framing of an ``.rrd`` file: where a file cut off mid-message stops being whole.

An ``.rrd`` file (rerun-sdk 0.41 to 0.46, the same framing in all of them) is a stream header
(12 bytes: ``b"RRF2"``, the writer's version, the encoding options), then messages, each a
16-byte header (kind: u64 little-endian, payload length in bytes: u64) and its payload. Kind 0
(End) closes the stream; a 32-byte stream footer (ending in ``b"RRF2FOOT"`` and a u32) may follow,
and then another stream may start. A writer killed between two messages leaves a file that ends
on a message boundary (it only lacks the End message and the footer); one killed during a write
leaves the last message incomplete.

Why this module exists: rerun-sdk 0.41's ``RrdReader`` refused a file with an incomplete last
message (RuntimeError), so the package could tell such a file from a whole one. rerun-sdk 0.46's
reader drops the incomplete message itself and only logs that on stderr from Rust, which Python
cannot see. :func:`incomplete_tail` finds the cut from the framing alone, so
:func:`clfadapt.io.recording.read_recording` warns (or, with ``repair=False``, refuses) the same
way with every supported rerun-sdk. It reads 16 bytes per message (seeks over the payloads).
"""

from __future__ import annotations

import struct
from pathlib import Path

__all__ = ["STREAM_MAGIC", "incomplete_tail"]

STREAM_MAGIC = b"RRF2"
_STREAM_HEADER = 12  # magic, version (4 bytes), encoding options (4 bytes)
_MESSAGE_HEADER = struct.Struct("<QQ")  # kind, payload length [bytes]
_FOOTER = 32  # after an End message: offsets, checksum, b"RRF2FOOT", format version
_FOOTER_MAGIC = b"RRF2FOOT"
_KIND_END = 0


def incomplete_tail(path: str | Path) -> int | None:
    """Byte offset where an incomplete last message (or header) starts, None if none.

    None also for a file that does not start with ``b"RRF2"`` or whose framing this module
    does not know (it then claims nothing; the reader decides). A file that ends on a message
    boundary without End message or footer (a writer killed between writes) is not cut: None.
    """
    path = Path(path)
    size = path.stat().st_size
    with path.open("rb") as f:
        start = 0
        while start < size:
            f.seek(start)
            head = f.read(_STREAM_HEADER)
            if len(head) < _STREAM_HEADER:
                n = min(len(head), 4)
                return start if head[:n] == STREAM_MAGIC[:n] else None
            if head[:4] != STREAM_MAGIC:
                return None  # not a stream we know: claim nothing
            off = start + _STREAM_HEADER
            while True:
                if off == size:
                    return None  # ends on a message boundary
                if off + _MESSAGE_HEADER.size > size:
                    return off  # cut inside a message header
                f.seek(off)
                kind, length = _MESSAGE_HEADER.unpack(f.read(_MESSAGE_HEADER.size))
                end = off + _MESSAGE_HEADER.size + length
                if end > size:
                    return off  # the payload runs past the end of the file
                off = end
                if kind == _KIND_END:
                    break
            left = size - off
            if left >= _FOOTER:
                f.seek(off + _FOOTER - 12)
                if f.read(8) == _FOOTER_MAGIC:
                    off += _FOOTER
            elif left > 0:
                f.seek(off)
                if not (left >= _STREAM_HEADER and f.read(4) == STREAM_MAGIC):
                    return off  # cut inside the stream footer
            start = off
    return None
