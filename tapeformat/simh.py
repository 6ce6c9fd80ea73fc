"""SIMH magtape record layer (docs/format.md section 1): stream items out of an image, write them.

:func:`iter_items` reads a path, a bytes-like object or a binary file object in chunks
(bounded memory: one chunk plus the current record) and yields :class:`Item` s in tape
order.  It never raises for corrupt data: every problem becomes an item status with
its byte offset.  A length word is never trusted beyond the bytes that remain: a
record whose length runs past the end of the image is reported ``truncated`` (or, if a
verified record starts later, the length word is reported corrupt and reading
resumes there).

Item kinds
----------
``record``  a data record: ``length`` from the length word (low 28 bits), ``bad`` when
            the drive-error flag (top nibble 0x8) is set, ``data`` the payload bytes.
            ``status``: ``ok``; ``no pad`` (odd length written without the pad byte,
            accepted); ``truncated`` (the image ends inside the record: ``data`` holds
            the bytes that remain); ``trailer mismatch`` (the trailing length word
            differs but the next item starts where this record says it ends);
            ``oversize`` (framing verified but longer than ``max_record_bytes``:
            ``data`` is None).
``mark``    a tape mark (0x00000000).
``eom``     end of medium (0xFFFFFFFF); reading stops there (``note`` counts bytes
            after it).
``gap``     an erase gap (0xFFFFFFFE), skipped.
``error``   bytes that are not a valid item: ``status`` ``reserved length word``,
            ``corrupt length word`` or ``truncated length word``; ``length`` is the
            number of bytes skipped until the next verified record (or the end).
``end``     the physical end of the image (always the last item); ``note`` says when
            the source was not a regular file (a FIFO or a device such as
            ``/dev/zero``, read as a bounded stream).
"""

from __future__ import annotations

import io
import os
import stat
import time
from dataclasses import dataclass
from typing import Iterator

import numpy as np

from tapeformat.errors import TapeFormatError

TAPE_MARK = 0x00000000
END_OF_MEDIUM = 0xFFFFFFFF
ERASE_GAP = 0xFFFFFFFE
BAD_FLAG = 0x80000000
LENGTH_MASK = 0x0FFFFFFF

#: records longer than this are verified by their trailer but not loaded
MAX_RECORD_BYTES = 1 << 20
#: longest record a resynchronisation search accepts as a candidate
RESYNC_MAX_RECORD = 1 << 16
_RESYNC_FIRST_WINDOW = 1 << 12
_RESYNC_MAX_WINDOW = 1 << 18
#: a path that is not a regular file is read as a stream, at most this much: a FIFO
#: (a tape piped in), and a device (``/dev/zero`` is no tape image: a glimpse is enough)
STREAM_LIMIT_BYTES = 256 << 20
DEVICE_LIMIT_BYTES = 1 << 20
#: a FIFO that no writer has opened is given this long for one to appear (then: no data)
FIFO_WAIT_S = 1.0


@dataclass(slots=True)
class Item:
    """One SIMH item (see the module docstring for kinds and statuses)."""

    kind: str
    offset: int = -1
    length: int = 0
    data: bytes | memoryview | None = None
    bad: bool = False
    status: str = "ok"
    note: str = ""
    tag: tuple | None = None  #: writer's label (run, record; -1 = header), for fault logs

    @property
    def end(self) -> int:
        """Byte offset just after this item (as framed on tape)."""
        if self.kind == "record":
            return self.offset + 8 + self.length + (self.length & 1 if self.status != "no pad" else 0)
        if self.kind in ("mark", "eom", "gap"):
            return self.offset + 4
        return self.offset + self.length


@dataclass(slots=True)
class Block:
    """A run of ``count`` consecutive plain records of the same ``length`` (no drive-error
    flag, trailers verified), as the bulk reader sees them: record k starts at byte
    ``offset + k * stride`` and its payload is ``data[k]`` (a ``(count, length)`` uint8
    array, possibly a view into the image)."""

    offset: int
    count: int
    length: int
    stride: int
    data: np.ndarray
    kind = "block"

    def items(self):
        """The same records as :class:`Item` s."""
        for k in range(self.count):
            yield Item("record", self.offset + k * self.stride, self.length, self.data[k].tobytes())


@dataclass(slots=True)
class MarkRun:
    """``count`` consecutive tape marks from byte ``offset`` (the bulk reader's form of
    a long run of marks, e.g. blank tape after the logical end)."""

    offset: int
    count: int
    kind = "marks"

    def items(self):
        """The same marks as :class:`Item` s."""
        for k in range(self.count):
            yield Item("mark", self.offset + 4 * k)


def _count_marks(get, off: int, size: int) -> int:
    """Consecutive tape-mark words from ``off`` (vectorised, window by window)."""
    total = 0
    win = 1 << 12
    while off + 4 <= size:
        n = min(win, (size - off) // 4)
        w = np.frombuffer(bytes(get(off, 4 * n)), dtype="<u4")
        nz = np.flatnonzero(w)
        if nz.size:
            return total + int(nz[0])
        total += n
        off += 4 * n
        win = min(2 * win, 1 << 20)
    return total


#: fewest consecutive equal records worth a bulk check, and most per block
_BULK_MIN = 4
_BULK_MAX = 8192


class _Source:
    """Random access to an image with one bounded buffer.

    A path that is not a regular file is read as a stream into memory: a FIFO up to
    :data:`STREAM_LIMIT_BYTES`, a device such as ``/dev/zero`` up to
    :data:`DEVICE_LIMIT_BYTES`; ``note`` then says what the path is and how much was read.
    """

    def __init__(self, src, chunk_bytes: int):
        self.fh = None
        self.mem = None
        self.own = False
        self.note = ""
        self.chunk = max(int(chunk_bytes), 4096)
        if isinstance(src, (bytes, bytearray, memoryview)):
            self.mem = memoryview(src).cast("B")
            self.size = len(self.mem)
            self.name = "<bytes>"
            return
        if isinstance(src, (str, os.PathLike)):
            path = os.fspath(src)
            if os.path.isdir(path):
                raise TapeFormatError(f"{path}: is a directory, not a tape image")
            self.name = path
            try:
                st = os.stat(path)
            except OSError as exc:
                raise TapeFormatError(f"{path}: cannot open ({exc.strerror or exc})") from None
            if not stat.S_ISREG(st.st_mode):
                self._read_stream(path, st.st_mode)
                return
            try:
                self.fh = open(path, "rb")
            except OSError as exc:
                raise TapeFormatError(f"{path}: cannot open ({exc.strerror or exc})") from None
            self.own = True
        elif hasattr(src, "read") and hasattr(src, "seek"):
            self.fh = src
            self.name = getattr(src, "name", "<file>")
        else:
            raise TapeFormatError(f"cannot read a tape from {type(src).__name__}")
        try:
            self.fh.seek(0, io.SEEK_END)
            self.size = self.fh.tell()
            self.fh.seek(0)
        except OSError as exc:
            raise TapeFormatError(f"{self.name}: not seekable ({exc})") from None
        self.buf = b""
        self.buf_start = 0

    def _read_stream(self, path: str, mode: int):
        """A FIFO, device or socket: read at most STREAM_LIMIT_BYTES (never blocks on a
        FIFO without a writer: that reads as no data)."""
        what = ("a FIFO" if stat.S_ISFIFO(mode) else "a character device" if stat.S_ISCHR(mode)
                else "a block device" if stat.S_ISBLK(mode) else "a socket" if stat.S_ISSOCK(mode)
                else "not a regular file")
        try:
            fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))
        except OSError as exc:
            raise TapeFormatError(f"{path}: cannot open ({exc.strerror or exc})") from None
        parts, total = [], 0
        limit = STREAM_LIMIT_BYTES if stat.S_ISFIFO(mode) else DEVICE_LIMIT_BYTES
        try:
            if hasattr(os, "set_blocking"):
                os.set_blocking(fd, True)
            waited = 0.0
            while total < limit:
                b = os.read(fd, min(1 << 20, limit - total))
                if not b:
                    if total == 0 and stat.S_ISFIFO(mode) and waited < FIFO_WAIT_S:
                        time.sleep(0.05)      # no writer yet: give one a moment to open it
                        waited += 0.05
                        continue
                    break
                parts.append(b)
                total += len(b)
            more = total >= limit and bool(os.read(fd, 1))
        except OSError as exc:
            raise TapeFormatError(f"{path}: cannot read ({exc.strerror or exc})") from None
        finally:
            os.close(fd)
        data = b"".join(parts)
        self.mem = memoryview(data)
        self.size = len(data)
        self.stream = True
        if more:
            self.note = (f"not a regular file ({what}): an endless or very long stream; "
                         f"read bounded, the first {total} bytes only")
        else:
            self.note = f"not a regular file ({what}): read as a stream, {total} bytes"

    def get(self, off: int, n: int):
        """Bytes ``[off, off + n)`` clipped to the image."""
        if n <= 0 or off >= self.size:
            return b""
        n = min(n, self.size - off)
        if self.mem is not None:
            return self.mem[off:off + n]
        bs = self.buf_start
        if off >= bs and off + n <= bs + len(self.buf):
            return self.buf[off - bs:off - bs + n]
        # a miss: load from a little before ``off`` (a resync looks back a few bytes and
        # forward up to a record), as a memoryview (slices are not copies)
        start = max(0, off - (self.chunk >> 3)) if n < self.chunk >> 1 else off
        self.fh.seek(start)
        self.buf = memoryview(self.fh.read(max(self.chunk, n + off - start)))
        self.buf_start = start
        return self.buf[off - start:off - start + n]

    def u32(self, off: int) -> int | None:
        b = self.get(off, 4)
        return int.from_bytes(b, "little") if len(b) == 4 else None

    def close(self):
        if self.own and self.fh is not None:
            self.fh.close()


def _resync(src: _Source, start: int) -> int | None:
    """First offset >= ``start`` where a record with a verified trailer begins.

    Every byte offset is a candidate (callers pass the first byte after the last good
    item, plus one, so garbage of any length before a record costs nothing).  The
    search runs in windows that grow from 4 KiB: candidates are the offsets whose
    length word has top nibble 0 or 8 and a length of 1 .. RESYNC_MAX_RECORD; only
    their trailers are gathered (no per-byte Python step, no array over the whole
    trailer reach).
    """
    pos = start
    win = _RESYNC_FIRST_WINDOW
    size = src.size
    while pos + 8 <= size:
        n = min(win, size - pos - 7)               # candidate starts pos .. pos + n - 1
        raw = np.frombuffer(bytes(src.get(pos, n + 3)), dtype=np.uint8)
        if raw.size < n + 3:
            return None
        w = raw.astype(np.uint32)
        le = w[:n] | (w[1:n + 1] << 8) | (w[2:n + 2] << 16) | (w[3:n + 3] << 24)
        length = le & LENGTH_MASK
        top = le >> 28
        idx = np.flatnonzero(((top == 0) | (top == 8)) & (length > 0) & (length <= RESYNC_MAX_RECORD))
        if idx.size:
            n_i = length[idx].astype(np.int64)
            t_pad = idx + 4 + n_i + (n_i & 1)
            t_raw = idx + 4 + n_i
            reach = int(min(t_pad.max() + 4, size - pos))
            buf = np.frombuffer(bytes(src.get(pos, reach)), dtype=np.uint8)
            good = np.zeros(idx.size, dtype=bool)
            for tpos in (t_pad, t_raw):                # padded, unpadded
                inside = tpos + 4 <= buf.size
                t = tpos[inside]
                tw = (buf[t].astype(np.int64) | (buf[t + 1].astype(np.int64) << 8)
                      | (buf[t + 2].astype(np.int64) << 16) | (buf[t + 3].astype(np.int64) << 24))
                good[inside] |= (tw & LENGTH_MASK) == n_i[inside]
            if good.any():
                return pos + int(idx[np.argmax(good)])
        pos += n
        win = min(2 * win, _RESYNC_MAX_WINDOW)
    return None


def _verified_record(src: _Source, pos: int) -> bool:
    """A record of 1 .. RESYNC_MAX_RECORD bytes with a matching trailer starts at ``pos``."""
    w = src.u32(pos)
    if w is None or (w >> 28) not in (0, 8):
        return False
    n = w & LENGTH_MASK
    if not 0 < n <= RESYNC_MAX_RECORD:
        return False
    for end in (pos + 8 + n + (n & 1), pos + 8 + n):
        t = src.u32(end - 4)
        if t is not None and (t & LENGTH_MASK) == n:
            return True
    return False


def _valid_at(src: _Source, pos: int, word: int) -> bool:
    """What follows a mark (or gap) at ``pos - 4`` reads as a valid item (or the end)."""
    if word == END_OF_MEDIUM:
        return False                      # nothing after EOM is read: always check
    w = src.u32(pos)
    if w is None:
        return True
    return w in (TAPE_MARK, END_OF_MEDIUM, ERASE_GAP) or _verified_record(src, pos) or (
        0 < (w & LENGTH_MASK) and (w >> 28) in (0, 8) and (w & LENGTH_MASK) > RESYNC_MAX_RECORD)


def iter_items(source, *, chunk_bytes: int = 1 << 20,
               max_record_bytes: int = MAX_RECORD_BYTES) -> Iterator[Item]:
    """Stream the items of a SIMH image.

    Parameters
    ----------
    source : path, bytes-like or seekable binary file object
    chunk_bytes : int
        Read-buffer size for files.
    max_record_bytes : int
        Longer records are verified by their trailer but their data is not loaded.

    Yields
    ------
    Item
        In tape order; the last one has kind ``end``.

    Raises
    ------
    TapeFormatError
        Only if ``source`` cannot be opened (a directory, a missing file, ...).
    """
    src = _Source(source, chunk_bytes)
    try:
        for it in _items(src, max_record_bytes, bulk=False):
            yield it
    finally:
        src.close()


def iter_blocks(source, *, chunk_bytes: int = 1 << 20,
                max_record_bytes: int = MAX_RECORD_BYTES) -> Iterator[Item | Block]:
    """Like :func:`iter_items`, but runs of equal plain records come as one :class:`Block`
    (the reader's fast path: no Python step per record)."""
    src = _Source(source, chunk_bytes)
    try:
        yield from _items(src, max_record_bytes, bulk=True)
    finally:
        src.close()


def _bulk(get, off: int, word: int, size: int, chunk: int) -> Block | None:
    """Verify as many records of length ``word`` as follow at ``off`` (vectorised)."""
    stride = 8 + word + (word & 1)
    k = min((size - off) // stride, _BULK_MAX, max(_BULK_MIN, chunk // stride))
    if k < _BULK_MIN:
        return None
    raw = np.frombuffer(get(off, k * stride), dtype=np.uint8)
    k = raw.size // stride
    rows = raw[: k * stride].reshape(k, stride)
    lead = (rows[:, 0].astype(np.uint32) | (rows[:, 1].astype(np.uint32) << 8)
            | (rows[:, 2].astype(np.uint32) << 16) | (rows[:, 3].astype(np.uint32) << 24))
    t = stride - 4
    trail = (rows[:, t].astype(np.uint32) | (rows[:, t + 1].astype(np.uint32) << 8)
             | (rows[:, t + 2].astype(np.uint32) << 16) | (rows[:, t + 3].astype(np.uint32) << 24))
    good = (lead == word) & (trail == word)
    m = k if good.all() else int(np.argmin(good))
    if m < 2:
        return None
    return Block(off, m, word, stride, rows[:m, 4:4 + word])


def _items(src: _Source, max_record_bytes: int, bulk: bool) -> Iterator[Item | Block]:
    off = 0
    size = src.size
    if src.mem is not None:
        mv = src.mem

        def get(o, n):
            return mv[o:o + n] if n > 0 else b""
    else:
        get = src.get
    frombytes = int.from_bytes
    while True:
        rem = size - off
        if rem <= 0:
            break
        if rem < 4:
            yield Item("error", off, rem, status="truncated length word")
            off = size
            break
        word = frombytes(get(off, 4), "little")
        if 0 < word <= LENGTH_MASK and word <= max_record_bytes:   # the common case
            end = off + 8 + word + (word & 1)
            if end <= size and frombytes(get(end - 4, 4), "little") == word:
                if bulk and frombytes(get(end, 4), "little") == word:
                    blk = _bulk(get, off, word, size, src.chunk)
                    if blk is not None:
                        yield blk
                        off += blk.count * blk.stride
                        continue
                yield Item("record", off, word, get(off + 4, word))
                off = end
                continue
        if bulk and word == TAPE_MARK and frombytes(get(off + 4, 4), "little") == TAPE_MARK:
            cnt = _count_marks(get, off, size)
            if cnt >= 4:          # the last one goes the ordinary way (stray-byte check)
                yield MarkRun(off, cnt - 1)
                off += 4 * (cnt - 1)
                continue
        if word in (TAPE_MARK, END_OF_MEDIUM, ERASE_GAP) and not _valid_at(src, off + 4, word):
            # a mark/EOM/gap word made of 1-3 stray bytes and the start of a length word?
            k = next((k for k in (1, 2, 3) if _verified_record(src, off + k)), 0)
            if k:
                yield Item("error", off, k, status="corrupt length word",
                           note=f"{k} unframed byte{'s' if k > 1 else ''} before the record at byte {off + k}")
                off += k
                continue
        if word == TAPE_MARK:
            yield Item("mark", off)
            off += 4
            continue
        if word == END_OF_MEDIUM:
            after = size - off - 4
            yield Item("eom", off, note=f"{after} bytes after end of medium ignored" if after else "")
            off = size
            break
        if word == ERASE_GAP:
            yield Item("gap", off)
            off += 4
            continue
        top = word >> 28
        if top not in (0, 8):
            nxt = _resync(src, off + 1)
            stop = size if nxt is None else nxt
            yield Item("error", off, stop - off, status="reserved length word",
                       note=f"length word 0x{word:08X}; {stop - off} bytes skipped")
            off = stop
            continue
        n = word & LENGTH_MASK
        bad = top == 8
        pad = n & 1
        end = off + 8 + n + pad
        if end > size and not (pad and off + 8 + n <= size):
            # the length runs past the image: a cut image, or a corrupt length word
            nxt = _resync(src, off + 1)
            if nxt is not None:
                yield Item("error", off, nxt - off, status="corrupt length word",
                           note=f"length word 0x{word:08X} runs past the end of the image "
                                f"({rem} bytes remain); {nxt - off} bytes skipped")
                off = nxt
                continue
            avail = max(0, min(n, size - off - 4, max_record_bytes))
            yield Item("record", off, n, bytes(get(off + 4, avail)), bad, "truncated",
                       note=f"{size - off - 4} of {n + pad + 4} bytes after the length word remain")
            off = size
            break
        trailer = frombytes(get(end - 4, 4), "little") if end <= size else None
        status = "ok"
        if trailer != word and not (n and trailer is not None and (trailer & LENGTH_MASK) == n
                                    and trailer >> 28 in (0, 8)):
            if pad and src.u32(off + 4 + n) == word:
                status, end = "no pad", off + 8 + n
            else:
                nxt = _resync(src, off + 1)
                if nxt == end:
                    status = "trailer mismatch"
                else:
                    stop = size if nxt is None else nxt
                    yield Item("error", off, stop - off, status="corrupt length word",
                               note=f"length word 0x{word:08X}, trailing length word "
                                    f"{'missing' if trailer is None else f'0x{trailer:08X}'}; "
                                    f"{stop - off} bytes skipped")
                    off = stop
                    continue
        if n > max_record_bytes:
            yield Item("record", off, n, None, bad, "oversize" if status == "ok" else status)
        else:
            yield Item("record", off, n, get(off + 4, n), bad, status)
        off = end
    yield Item("end", size, note=src.note)


# ----------------------------------------------------------------------------- writing
def frame_record(data: bytes, bad: bool = False) -> bytes:
    """One record as framed on tape: length, data, pad, length."""
    n = len(data)
    if n > LENGTH_MASK:
        raise TapeFormatError(f"record of {n} bytes is too long for a SIMH length word")
    lw = (n | (BAD_FLAG if bad else 0)).to_bytes(4, "little")
    return b"".join((lw, data, b"\x00" if n & 1 else b"", lw))


_MARK = TAPE_MARK.to_bytes(4, "little")
_EOM = END_OF_MEDIUM.to_bytes(4, "little")
_GAP = ERASE_GAP.to_bytes(4, "little")


def framed_size(it: Item) -> int:
    """Bytes an item takes on the image: a record with its two length words and pad
    byte, 4 for a mark, end of medium or erase gap, the bytes of raw garbage."""
    if it.kind == "record":
        n = len(it.data)
        return 8 + n + (n & 1)
    if it.kind in ("mark", "eom", "gap"):
        return 4
    if it.kind == "raw":
        return len(it.data)
    return 0


def serialize(items) -> bytes:
    """Items -> image bytes.

    Kinds written: ``record`` (``data``, ``bad``), ``mark``, ``eom``, ``gap`` and
    ``raw`` (``data`` written verbatim, e.g. a corrupt length word in a test);
    ``end`` and ``error`` items are ignored.
    """
    parts = []
    for it in items:  # one step per record, never per word
        k = it.kind
        if k == "record":
            parts.append(frame_record(bytes(it.data), it.bad))
        elif k == "mark":
            parts.append(_MARK)
        elif k == "eom":
            parts.append(_EOM)
        elif k == "gap":
            parts.append(_GAP)
        elif k == "raw":
            parts.append(bytes(it.data))
        elif k in ("end", "error"):
            continue
        else:
            raise TapeFormatError(f"cannot write an item of kind {k!r}")
    return b"".join(parts)
