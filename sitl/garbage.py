"""Hostile bytes for fault injection: random chunks, bit flips and mutated MAVLink frames.

Everything draws from a caller's `random.Random`, so a seed reproduces the same bytes.
A mutation breaks the frame's CRC or its framing: one to three flipped bits (always caught
by the CRC-16, or by the framing when they hit the header), a truncated frame, a wrong
length byte, random bytes spliced in. The last two pass the 16-bit CRC by chance once in
65 536, so a receiver must still expect a rare valid-looking message from noise. Pure: no
I/O.
"""

from __future__ import annotations

import random
from collections.abc import Callable, Iterator, Sequence


def flip_bits(data: bytes, bits: int, rng: random.Random) -> bytes:
    """`data` with `bits` distinct bits inverted (all of them if it has fewer)."""
    if not data:
        return data
    out = bytearray(data)
    for position in rng.sample(range(len(out) * 8), min(bits, len(out) * 8)):
        out[position // 8] ^= 1 << (position % 8)
    return bytes(out)


def random_chunks(total_bytes: int, max_chunk: int, rng: random.Random) -> Iterator[bytes]:
    """Random bytes, `total_bytes` in all, in chunks of 1..`max_chunk` bytes."""
    left = total_bytes
    while left > 0:
        size = min(left, rng.randint(1, max_chunk))
        left -= size
        yield rng.randbytes(size)


def _flip(frame: bytes, rng: random.Random) -> bytes:
    return flip_bits(frame, rng.randint(1, 3), rng)


def _truncate(frame: bytes, rng: random.Random) -> bytes:
    return frame[: rng.randint(1, max(1, len(frame) - 1))]


def _wrong_length(frame: bytes, rng: random.Random) -> bytes:
    length = (frame[1] + rng.randint(1, 255)) % 256
    return frame[:1] + bytes([length]) + frame[2:]


def _splice(frame: bytes, rng: random.Random) -> bytes:
    cut = rng.randint(1, max(1, len(frame) - 1))
    return frame[:cut] + rng.randbytes(rng.randint(1, 8)) + frame[cut:]


_MUTATIONS: tuple[Callable[[bytes, random.Random], bytes], ...] = (
    _flip,
    _truncate,
    _wrong_length,
    _splice,
)


def mutate_frame(frame: bytes, rng: random.Random) -> bytes:
    """`frame` broken in one of four ways: bits, truncation, length byte, splice."""
    if len(frame) < 2:
        raise ValueError(f"a frame has at least 2 bytes, got {len(frame)}")
    return rng.choice(_MUTATIONS)(frame, rng)


def mutated_frames(frames: Sequence[bytes], count: int, rng: random.Random) -> Iterator[bytes]:
    """`count` mutations of frames picked at random from `frames` (valid packed frames)."""
    if not frames:
        raise ValueError("no frames to mutate")
    for _ in range(count):
        yield mutate_frame(rng.choice(frames), rng)
