#!/usr/bin/env python3
"""The exact optimum of the modified minesweeper with local moves, by plain
memoised recursion in Python: the reference `hypodagger bench --only optimal`
times the Rust solver against (and checks its value with).

The same definition as experts/src/optimal.rs, written from it, not from its
code: the state is (agent's cell, frozenset of consistent poses); a cell is
*determined* when every pose gives it the same number (never a mine); the
agent walks a shortest path over determined cells (one action per step) and
opens an adjacent undetermined cell t, paying d(c, t) actions, F with the
probability that t is a mine, and otherwise the value of (t, poses giving
t's number). One pose left ends the episode. No bitsets, no pruning, no
threads: what a researcher would write first.

    python3 examples/optimal_brute.py --rows 6 --cols 6 [--mine-cost 100]

prints one JSON line: cost, p_mine, actions (averaged over every (pose, safe
start) pair, the start opened for free), states, seconds.
"""

import argparse
import json
import sys
import time
from collections import deque

H = ["#.#", "###", "#.#"]


def rotate(shape):
    """The shape turned 90 degrees clockwise."""
    rows, cols = len(shape), len(shape[0])
    return ["".join(shape[rows - 1 - r][c] for r in range(rows)) for c in range(cols)]


def poses(rows, cols, shape, rotations):
    """Every placement inside the board, distinct footprints once."""
    seen, out = set(), []
    for rot in rotations:
        s = shape
        for _ in range(rot // 90):
            s = rotate(s)
        cells = [(r, c) for r in range(len(s)) for c in range(len(s[0])) if s[r][c] == "#"]
        for top in range(rows - len(s) + 1):
            for left in range(cols - len(s[0]) + 1):
                fp = frozenset((top + r) * cols + left + c for r, c in cells)
                if fp not in seen:
                    seen.add(fp)
                    out.append(fp)
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--rows", type=int, default=6)
    ap.add_argument("--cols", type=int, default=6)
    ap.add_argument("--mine-cost", type=float, default=100.0)
    ap.add_argument("--rotations", default="0,90")
    a = ap.parse_args()
    rows, cols, F = a.rows, a.cols, a.mine_cost
    fps = poses(rows, cols, H, [int(x) for x in a.rotations.split(",")])
    n = rows * cols
    nbrs = [
        [
            (r + dr) * cols + (c + dc)
            for dr in (-1, 0, 1)
            for dc in (-1, 0, 1)
            if (dr or dc) and 0 <= r + dr < rows and 0 <= c + dc < cols
        ]
        for r in range(rows)
        for c in range(cols)
    ]
    MINE = 9
    # outcome[t][p]: what opening t shows under pose p.
    outcome = [
        [MINE if t in fp else sum(1 for j in nbrs[t] if j in fp) for fp in fps] for t in range(n)
    ]
    memo = {}
    sys.setrecursionlimit(100000)

    def value(c, S):
        if len(S) <= 1:
            return (0.0, 0.0, 0.0)
        key = (c, S)
        if key in memo:
            return memo[key]

        def determined(t):
            ks = {outcome[t][p] for p in S}
            return len(ks) == 1 and MINE not in ks

        dist, seen, q, targets = {c: 0}, {c}, deque([c]), []
        while q:
            i = q.popleft()
            for j in nbrs[i]:
                if j in seen:
                    continue
                seen.add(j)
                if determined(j):
                    dist[j] = dist[i] + 1
                    q.append(j)
                else:
                    targets.append((dist[i] + 1, j))
        best = None
        for d, t in targets:
            groups = {}
            for p in S:
                groups.setdefault(outcome[t][p], []).append(p)
            pm = len(groups.get(MINE, [])) / len(S)
            cost, pmine, acts = d + pm * F, pm, float(d)
            for k, ps in groups.items():
                if k == MINE:
                    continue
                w = len(ps) / len(S)
                v = value(t, frozenset(ps))
                cost, pmine, acts = cost + w * v[0], pmine + w * v[1], acts + w * v[2]
            if best is None or cost < best[0] - 1e-12:
                best = (cost, pmine, acts)
        memo[key] = best
        return best

    t0 = time.time()
    total, pairs = [0.0, 0.0, 0.0], 0
    allp = range(len(fps))
    for c in range(n):
        groups = {}
        for p in allp:
            groups.setdefault(outcome[c][p], []).append(p)
        for k, ps in groups.items():
            if k == MINE:
                continue
            v = value(c, frozenset(ps))
            for i in range(3):
                total[i] += len(ps) * v[i]
            pairs += len(ps)
    print(
        json.dumps(
            {
                "rows": rows,
                "cols": cols,
                "poses": len(fps),
                "pairs": pairs,
                "cost": total[0] / pairs,
                "p_mine": total[1] / pairs,
                "actions": total[2] / pairs,
                "states": len(memo),
                "seconds": time.time() - t0,
            }
        )
    )


if __name__ == "__main__":
    main()
