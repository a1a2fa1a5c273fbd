"""The validation page's closest body pairs rank the same in every run, ties included (the symmetric
robot's left and right pairs tie at a symmetric pose: their order must not follow the string hash)."""

import numpy as np

from sim.checks.collision import closest_pairs
from sim.model import build, initial_state


def test_tied_pairs_rank_by_name_not_by_hash(op3):
    sim = build(op3)
    d = initial_state(sim, np.asarray(op3.rest, dtype=np.float64))
    qpos = np.repeat(d.qpos[None, :], 2, axis=0)
    ranked = closest_pairs(sim.model, qpos, sim.floor_geom, n_pairs=50)
    minima = [(float(v.min()), key) for key, v in ranked.items()]
    ties = len(minima) - len({round(m, 9) for m, _ in minima})
    assert ties > 0, "no tie at the symmetric rest pose: nothing tested"
    assert minima == sorted(minima)  # by distance, then by the pair's names
