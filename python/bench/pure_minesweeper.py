"""A straightforward pure-Python/numpy minesweeper with the exact hypothesis
update, written for the speed benchmark (env_speed.py) from the paper's
definition, not from the Rust code: the same observations (the 8
neighbours' 3x3 inverse-distance templates), actions and endings as
``hypodagger/Minesweeper-v0`` with the default ``[features]``.
python/tests/test_pure_python.py checks it against the Rust env step by step.
"""

import numpy as np

DIRECTIONS = [(-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1)]
MINE = 9


def shape_cells(rows):
    cells = [(r, c) for r, line in enumerate(rows) for c, ch in enumerate(line) if ch == "#"]
    return normalised(cells)


def normalised(cells):
    r0 = min(r for r, _ in cells)
    c0 = min(c for _, c in cells)
    return sorted((r - r0, c - c0) for r, c in cells)


def rotated(cells, degrees):
    for _ in range((degrees // 90) % 4):
        h = max(r for r, _ in cells) + 1
        cells = normalised([(c, h - 1 - r) for r, c in cells])
    return cells


class PureMinesweeper:
    """Poses: every placement of the shape at each rotation (duplicate
    footprints once). State: the opened cells, the agent's cell, the
    consistent poses (an index array)."""

    def __init__(self, rows=10, cols=10, shape=("#.#", "###", "#.#"), rotations=(0, 90), max_actions=100):
        self.rows, self.cols, self.max_actions = rows, cols, max_actions
        base = shape_cells(shape)
        seen, footprints = set(), []
        for rot in rotations:
            s = rotated(base, rot)
            h, w = max(r for r, _ in s) + 1, max(c for _, c in s) + 1
            for r in range(rows - h + 1):
                for c in range(cols - w + 1):
                    fp = tuple(sorted((r + dr) * cols + c + dc for dr, dc in s))
                    if fp not in seen:
                        seen.add(fp)
                        footprints.append(fp)
        self.footprints = footprints
        n = rows * cols
        self.cover = np.zeros((len(footprints), n), dtype=bool)
        for p, fp in enumerate(footprints):
            self.cover[p, list(fp)] = True
        # outcome[p, cell]: 9 on the footprint, else its mines among the 8 neighbours.
        grid = self.cover.reshape(len(footprints), rows, cols).astype(np.int8)
        padded = np.pad(grid, ((0, 0), (1, 1), (1, 1)))
        counts = sum(
            padded[:, 1 + dr : 1 + dr + rows, 1 + dc : 1 + dc + cols] for dr, dc in DIRECTIONS
        ).reshape(len(footprints), n)
        self.outcome = np.where(self.cover, MINE, counts).astype(np.int8)
        self.coords = np.array([(i // cols, i % cols) for i in range(n)])

    def footprint_of(self, row, col, rotation, shape=("#.#", "###", "#.#")):
        s = rotated(shape_cells(shape), rotation)
        return self.footprints.index(tuple(sorted((row + dr) * self.cols + col + dc for dr, dc in s)))

    def reset_to(self, pose, start):
        self.pose, self.at, self.actions, self.done = pose, start, 0, None
        self.alive = np.arange(len(self.footprints))
        self.opened = {}
        self._open(start)
        return self.observation()

    def reset(self, rng):
        pose = int(rng.integers(len(self.footprints)))
        safe = np.flatnonzero(~self.cover[pose])
        return self.reset_to(pose, int(rng.choice(safe)))

    def _open(self, cell):
        k = int(self.outcome[self.pose, cell])
        self.opened[cell] = k
        # A mine too says something: the poses left are those that cover it.
        self.alive = self.alive[self.outcome[self.alive, cell] == k]

    def neighbour(self, cell, d):
        r, c = divmod(cell, self.cols)
        r, c = r + DIRECTIONS[d][0], c + DIRECTIONS[d][1]
        return r * self.cols + c if 0 <= r < self.rows and 0 <= c < self.cols else None

    def idt(self, cells):
        """1 / (1 + distance to the nearest cell a consistent pose covers), per cell."""
        covered = np.flatnonzero(self.cover[self.alive].any(axis=0))
        if covered.size == 0:
            return np.zeros(len(cells))
        a = self.coords[cells][:, None, :] - self.coords[covered][None, :, :]
        return 1.0 / (1.0 + np.sqrt((a * a).sum(axis=2).min(axis=1)))

    def observation(self):
        obs = np.zeros((8, 1, 3, 3), dtype=np.float32)
        r0, c0 = divmod(self.at, self.cols)
        window = [
            (r, c)
            for r in range(r0 - 2, r0 + 3)
            for c in range(c0 - 2, c0 + 3)
            if 0 <= r < self.rows and 0 <= c < self.cols
        ]
        values = dict(zip(window, self.idt([r * self.cols + c for r, c in window])))
        for d, (dr, dc) in enumerate(DIRECTIONS):
            if self.neighbour(self.at, d) is None:
                continue
            for i, er in enumerate((-1, 0, 1)):
                for j, ec in enumerate((-1, 0, 1)):
                    obs[d, 0, i, j] = values.get((r0 + dr + er, c0 + dc + ec), 0.0)
        return obs

    def legal(self):
        return np.array([self.neighbour(self.at, d) is not None for d in range(8)])

    def step(self, d):
        """As the Gymnasium env: (obs, reward, terminated, truncated, info)."""
        to = self.neighbour(self.at, d)
        self.actions += 1
        if to is not None:
            self.at = to
            self._open(to)
            if self.opened[to] == MINE:
                self.done = "mine"
            elif len(self.alive) == 1:
                self.done = "success"
        if self.done is None and self.actions >= self.max_actions:
            self.done = "budget"
        reward = 1.0 if self.done == "success" else 0.0
        terminated = self.done in ("mine", "success")
        return self.observation(), reward, terminated, self.done == "budget", {"hypotheses": len(self.alive)}
