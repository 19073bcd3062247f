"""The MDP pinned on hand-made numbers (SPEC.md "States, transitions, rewards")."""

from __future__ import annotations

import numpy as np
import pytest

from policies.world.model import CHARGING_ENERGY, PAPER, Model


def test_sizes_and_indexing_of_micro(micro):
    m = Model(micro(), PAPER)  # G = 3 (L = 1), E = 4, A = 2
    assert (m.G, m.E, m.A, m.n_flying, m.n_states) == (3, 4, 2, 15, 18)
    assert m.flying(2, 3) == 13
    assert m.charging(1) == 16
    assert m.start_state == 4
    assert m.decision_mask().tolist() == [False, True, True, True, True] * 3 + [False] * 3


def test_rewards_by_hand(micro):
    m = Model(micro(), PAPER)
    # Ω + w1·K_c·p_c − w2·m_a with Ω = 3, w1 = 1, w2 = 0.5; K = (4, 6, 2), p = (0.1, 0.7, 0.3).
    want = np.array(
        [
            [3 + 0.4 - 0.5, 3 + 0.4 - 1.0],
            [3 + 4.2 - 0.5, 3 + 4.2 - 1.0],
            [3 + 0.6 - 0.5, 3 + 0.6 - 1.0],
        ]
    )
    assert m.flying_reward == pytest.approx(want)


def test_transitions_by_hand(micro):
    m = Model(micro(), PAPER)
    nxt = m.flying_next
    # (g=0, e=4) slow: one location on, one unit spent → (1, 3) = 8; fast: two on, two spent → (2, 2) = 12.
    assert nxt[0, 4].tolist() == [8, 12]
    # Wrapping round the route: (2, 3) slow → (0, 2) = 2; fast → (1, 1) = 6.
    assert nxt[2, 3].tolist() == [2, 6]
    # Energy never goes below 0: (2, 1) fast → (1, 0) = 5.
    assert nxt[2, 1, 1] == 5
    # Depleted (g, 0): every action leads to CH(g).
    assert nxt[:, 0].tolist() == [[15, 15], [16, 16], [17, 17]]
    assert m.swap_probability == 0.5


def test_tiny_locations_and_observations(tiny):
    m = Model(tiny, PAPER)  # 2 cells × 4 locations, E = 12, speeds advance 1 and 2
    assert (m.G, m.E, tiny.L, tiny.advance) == (8, 12, 4, (1, 2))
    # (g=3, e=12) fast: g = 5 is cell 1, location 1, with 10 units left.
    s = m.flying_next[3, 12, 1]
    assert s == 5 * 13 + 10
    assert m.observation(int(s)) == (1, 1, 10)
    assert m.observation(m.charging(6)) == (1, 2, CHARGING_ENERGY)
    assert m.mean_packets.tolist() == [0.4] * 4 + [4.8] * 4
