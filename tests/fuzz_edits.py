"""A serialized FMU state as the fuzzers (native_fuzz.py, native_fuzz3.py) damage it before
deserializing it again."""

from __future__ import annotations

import random

#: the edits a deserializer must refuse (2, a flipped bit, may land where it is harmless)
REFUSED = (1, 3, 4)


def damage(rng: random.Random, data: bytearray) -> tuple[int, bytearray]:
    """(edit, data after it): 0 none, 1 truncated, 2 one bit flipped, 3 random bytes of the
    same length, 4 one byte appended."""
    edit = rng.randrange(5)
    if edit == 1:
        data = data[:rng.randrange(len(data))]
    elif edit == 2:
        data[rng.randrange(len(data))] ^= 1 << rng.randrange(8)
    elif edit == 3:
        data = bytearray(rng.randbytes(len(data)))
    elif edit == 4:
        data += b"\0"
    return edit, data
