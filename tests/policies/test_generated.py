"""Generated worlds: valid scenarios, the same from the same seed, and six_cell's chains."""

from __future__ import annotations

import numpy as np

from policies.study.generated import six_cell, suite
from policies.world.model import Model
from policies.world.scenario import from_dict


def test_suite_is_reproducible_and_every_world_round_trips_through_validation():
    worlds = suite(12, seed=3)
    assert [w.fingerprint() for w in worlds] == [w.fingerprint() for w in suite(12, seed=3)]
    assert worlds[0].fingerprint() != suite(1, seed=4)[0].fingerprint()
    for world in worlds:
        assert from_dict(world.to_dict()).fingerprint() == world.fingerprint()
    # The family is wide: several cell counts, level counts and discounts.
    assert len({w.N for w in worlds}) >= 3 and len({w.A for w in worlds}) >= 2
    assert len({w.gamma for w in worlds}) == len(worlds)


def test_six_cell_keeps_g_plus_e_fixed_within_a_battery():
    world = six_cell(0)
    assert (world.N, world.L, world.gamma) == (6, 10, 0.95)
    assert list(world.advance) == list(world.uav.energy_cost) == [1, 2, 3]
    # In the model, every slot flown from (g, e) with energy left after it keeps (g + e) mod G.
    model = Model(world)
    nxt = model.flying_next  # state index g'·(E + 1) + e'
    g, e = np.meshgrid(np.arange(world.G), np.arange(world.E + 1), indexing="ij")
    g_next, e_next = np.divmod(nxt, world.E + 1)
    flown = (e[..., None] >= 1) & (nxt < model.n_flying) & (e_next >= 1)
    chain = (g + e) % world.G
    assert np.all(((g_next + e_next) % world.G == chain[..., None])[flown])
    assert np.unique(chain[:, 1:]).size == 60
