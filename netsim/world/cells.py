"""Items hashed to square cells: the neighbour look-up behind random placements."""

from __future__ import annotations

from collections.abc import Callable

Cells = dict[tuple[int, int], list[int]]


def clash_nearby(cells: Cells, cx: int, cy: int, clash: Callable[[int], bool]) -> bool:
    """Whether an item of the 3 × 3 block of cells around (cx, cy) clashes. With cells at
    least as wide as the clash distance, no item farther away can."""
    return any(clash(j) for dx in (-1, 0, 1) for dy in (-1, 0, 1) for j in cells.get((cx + dx, cy + dy), ()))
