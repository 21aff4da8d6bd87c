"""Heights and ways over the LIBERO-Goal scene's boxes: how high a footprint must pass, whether it is
clear of what stands above a floor, and a grid path (`plan_path`) for sliding an object past obstacles."""

from __future__ import annotations

import numpy as np

TABLE_TOP = 0.90  # m: LIBERO's table surface, the floor of every height search


def height_under(boxes, low_xy: np.ndarray, high_xy: np.ndarray, below: float = np.inf) -> float:
    """The highest top, lower than `below`, of the boxes that overlap the rectangle [low_xy, high_xy]."""
    lows, highs = boxes
    overlap = np.all(lows[:, :2] < high_xy, axis=1) & np.all(highs[:, :2] > low_xy, axis=1)
    tops = highs[overlap & (highs[:, 2] < below), 2]
    return float(max(tops.max(initial=TABLE_TOP), TABLE_TOP))


def swept_height(boxes, start: np.ndarray, end: np.ndarray, half: float) -> float:
    """The highest top along the way of a square footprint (half-width `half`) from `start` to `end` (xy)."""
    steps = max(2, int(np.ceil(np.linalg.norm(end - start) / 0.01)) + 1)
    return max(height_under(boxes, p - half, p + half) for p in np.linspace(start[:2], end[:2], steps))


def clear_of(boxes, points: np.ndarray, half: float, floor: float) -> np.ndarray:
    """For each xy point, whether a square footprint (half-width `half`) there overlaps no box whose top
    is above `floor`."""
    lows, highs = boxes
    tall = highs[:, 2] > floor
    low, high = lows[tall, :2], highs[tall, :2]
    points = np.atleast_2d(points)
    overlap = np.all(low[None] < points[:, None] + half, axis=-1) & np.all(
        high[None] > points[:, None] - half, axis=-1
    )
    return ~overlap.any(axis=1)


def segment_clear(boxes, a: np.ndarray, b: np.ndarray, half: float, floor: float) -> bool:
    steps = max(2, int(np.ceil(np.linalg.norm(b - a) / 0.005)) + 1)
    return bool(clear_of(boxes, np.linspace(a, b, steps), half, floor).all())


def plan_path(
    boxes, start: np.ndarray, goal: np.ndarray, half: float, floor: float, cell: float = 0.01
) -> list[np.ndarray]:
    """Waypoints (xy, the goal last) for sliding a footprint from `start` to `goal` past the boxes standing
    above `floor`: the shortest way on a `cell` grid around the two (8-connected), pulled straight where
    a segment is clear. Where no way is clear, a footprint up to 2 cm narrower is tried; then the straight
    way."""
    for narrower in (0.0, 0.01, 0.02):
        way = grid_path(boxes, start, goal, half - narrower, floor, cell)
        if way is not None:
            return way
    return [np.asarray(goal, dtype=float)]


def grid_path(
    boxes, start: np.ndarray, goal: np.ndarray, half: float, floor: float, cell: float
) -> list[np.ndarray] | None:
    """`plan_path` for one footprint: None where no way is clear (the start and goal cells count as free)."""
    import heapq

    lo = np.minimum(start, goal) - 0.15
    shape = tuple(int(n) for n in np.ceil((np.maximum(start, goal) + 0.15 - lo) / cell) + 1)
    xs, ys = np.meshgrid(np.arange(shape[0]), np.arange(shape[1]), indexing="ij")
    centres = lo + cell * np.stack([xs.ravel(), ys.ravel()], axis=1)
    free = clear_of(boxes, centres, half + cell / 2, floor).reshape(shape)  # a step between free cells: clear
    first, last = (tuple(np.round((p - lo) / cell).astype(int)) for p in (start, goal))
    free[first] = free[last] = True
    cost, came, queue = {first: 0.0}, {}, [(0.0, first)]
    while queue:
        c, node = heapq.heappop(queue)
        if node == last:
            break
        if c > cost[node]:
            continue
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                nxt = (node[0] + dx, node[1] + dy)
                if (dx or dy) and 0 <= nxt[0] < shape[0] and 0 <= nxt[1] < shape[1] and free[nxt]:
                    step = c + (1.4142 if dx and dy else 1.0)
                    if step < cost.get(nxt, np.inf):
                        cost[nxt], came[nxt] = step, node
                        heapq.heappush(queue, (step, nxt))
    if last not in came and last != first:
        return None
    cells = [last]
    while cells[-1] != first:
        cells.append(came[cells[-1]])
    path = [np.asarray(start, dtype=float)] + [lo + cell * np.array(n) for n in reversed(cells[1:-1])]
    path.append(np.asarray(goal, dtype=float))
    waypoints, here = [], 0
    while here < len(path) - 1:  # the farthest point a clear straight segment reaches, in turn
        reach = next(
            j
            for j in range(len(path) - 1, here, -1)
            if j == here + 1 or segment_clear(boxes, path[here], path[j], half, floor)
        )
        waypoints.append(path[reach])
        here = reach
    return waypoints
