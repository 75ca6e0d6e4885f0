"""Orders in which the virtual robot visits the passes: back and forth, or racetrack blocks that
replace adjacent U-turns by shifted turns (paper Fig. 5c)."""
from __future__ import annotations

import numpy as np


def boustrophedon(count: int) -> np.ndarray:
    """0, 1, 2, ...: every turn joins adjacent passes."""
    return np.arange(count)


def _block(first: int, size: int) -> list[int]:
    """Racetrack over `size` passes from `first`: 0, h', 1, h'+1, ... so that jumps are about size/2."""
    half = (size + 1) // 2
    low = list(range(first, first + half))
    high = list(range(first + half, first + size))
    order = []
    for i, p in enumerate(low):
        order.append(p)
        if i < len(high):
            order.append(high[i])
    return order


def racetrack(count: int, h: int) -> np.ndarray:
    """Blocks of 2h passes visited 0, h, 1, h+1, ..., h-1, 2h-1; every other block mirrored so that
    moving to the next block is a jump of about 2h too. Leftover passes join the last block."""
    size = 2 * h
    sizes = [size] * (count // size)
    if count % size:
        if sizes:
            sizes[-1] += count % size
        else:
            sizes = [count]
    order: list[int] = []
    first, mirrored = 0, False
    for n in sizes:
        block = _block(first, n)
        if mirrored:
            block = [2 * first + n - 1 - p for p in block]
        order += block
        first += n
        mirrored = not mirrored
    return np.asarray(order, dtype=int)
