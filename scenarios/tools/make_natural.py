"""Writes scenarios/forest.toml and scenarios/mixed.toml: the hand-designed layout
(threats, ridge, clearings, buildings) plus vegetation scattered with a fixed seed.
Run from the repository root: ``python scenarios/tools/make_natural.py``. The TOML
files are the source of truth; this script only documents how they were made."""
import math
import sys

import numpy as np


def trees_in(rng, region, n, avoid, min_gap=2.2):
    x0, y0, x1, y1 = region
    pts = []
    for _ in range(n * 30):
        if len(pts) >= n:
            break
        p = rng.uniform([x0, y0], [x1, y1])
        if any(f(p) for f in avoid):
            continue
        if all(math.dist(p, q) >= min_gap for q, _ in pts):
            pts.append((p, rng.random()))
    return pts


def tree_toml(p, r):
    th = round(4 + 4 * r, 1)
    cr = round(1.8 + 1.5 * r, 1)
    return (f'[[objects]]\nkind = "tree"\ncenter = [{p[0]:.1f}, {p[1]:.1f}]\ntrunk_radius_m = {0.2 + 0.25 * r:.2f}\n'
            f'trunk_height_m = {th}\ncanopy_radius_m = {cr}\ncanopy_base_m = {max(round(th - cr, 1), 2.2)}\n')


def bush_toml(p, r):
    return f'[[objects]]\nkind = "bush"\ncenter = [{p[0]:.1f}, {p[1]:.1f}]\nradius_m = {0.8 + 0.8 * r:.2f}\nheight_m = {0.9 + 0.9 * r:.2f}\n'


def rock_toml(p, r):
    return f'[[objects]]\nkind = "rock"\ncenter = [{p[0]:.1f}, {p[1]:.1f}]\nradius_m = {0.5 + 0.6 * r:.2f}\nheight_m = {0.4 + 0.6 * r:.2f}\n'


def near(c, r):
    return lambda p: math.dist(p, c) < r


def in_box(x0, y0, x1, y1):
    return lambda p: x0 <= p[0] <= x1 and y0 <= p[1] <= y1


def off_route(route, width=1.8):
    """Keep a drivable corridor along the reference covert route (vegetation stays out)."""
    r = np.asarray(route, dtype=float)

    def inside(p):
        for a, b in zip(r[:-1], r[1:]):
            t = np.clip(np.dot(p - a, b - a) / np.dot(b - a, b - a), 0, 1)
            if np.linalg.norm(p - (a + t * (b - a))) < width:
                return True
        return False
    return inside


def forest():
    rng = np.random.default_rng(2024)
    head = open("scenarios/tools/forest_head.toml").read()
    keep = [near((8, 60), 4), near((112, 60), 4), in_box(0, 48, 120, 76),  # start, goal, the meadow
            off_route([(8, 60), (8, 48), (14, 26), (40, 24), (80, 24), (106, 26), (112, 48), (112, 60)])]
    body = []
    for p, r in trees_in(rng, (2, 2, 118, 47), 150, keep, 2.6):
        body.append(tree_toml(p, r))
    for p, r in trees_in(rng, (2, 2, 118, 45), 70, keep + [in_box(10, 21, 110, 27)], 2.8):
        body.append(bush_toml(p, r))
    for p, r in trees_in(rng, (2, 78, 118, 118), 45, keep + [near((40, 100), 6), near((85, 96), 6)], 3.0):
        body.append(tree_toml(p, r))
    for p, r in trees_in(rng, (2, 2, 118, 118), 10, keep + [in_box(10, 21, 110, 27)], 4.0):
        body.append(rock_toml(p, r))
    return head + "\n" + "\n".join(body)


def mixed():
    rng = np.random.default_rng(77)
    head = open("scenarios/tools/mixed_head.toml").read()
    keep = [near((10, 8), 4), near((108, 100), 4),
            off_route([(10, 8), (30, 6), (60, 6), (70, 6), (86, 20), (86, 80), (96, 96), (108, 100)])]
    blocks = [in_box(30, 56, 52, 72), in_box(66, 28, 86, 42), in_box(20, 84, 34, 102)]  # buildings in the head
    lane = [in_box(0, 0, 60, 12), in_box(48, 0, 60, 50), in_box(48, 44, 120, 56)]  # keep the covert lanes drivable
    body = []
    for p, r in trees_in(rng, (62, 2, 118, 46), 45, keep + blocks + lane, 2.5):
        body.append(tree_toml(p, r))
    for p, r in trees_in(rng, (2, 14, 46, 50), 30, keep + blocks + lane, 2.5):
        body.append(tree_toml(p, r))
    for p, r in trees_in(rng, (62, 2, 118, 46), 25, keep + blocks + lane, 2.5):
        body.append(bush_toml(p, r))
    for p, r in trees_in(rng, (2, 14, 46, 50), 15, keep + blocks + lane, 2.5):
        body.append(bush_toml(p, r))
    return head + "\n" + "\n".join(body)


if __name__ == "__main__":
    which = sys.argv[1:] or ["forest", "mixed"]
    for w in which:
        text = {"forest": forest, "mixed": mixed}[w]()
        open(f"scenarios/{w}.toml", "w").write(text)
        print("wrote", w)
