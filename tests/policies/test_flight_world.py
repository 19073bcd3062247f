"""The flight world (docs/flight-world.md): time away by location, the reserve, and the exact
machinery held against independent computations on it."""

from __future__ import annotations

import numpy as np
import pytest

from policies.artifacts.artifact import read_artifact, write_artifact
from policies.cli import main
from policies.exact.baselines import fixed_speed
from policies.exact.evaluation import discounted_values, exact_figures, monte_carlo
from policies.exact.solver import relative_value_iteration, solve_average, solve_discounted, value_iteration
from policies.world.flight import back_transit, flight_away, out_transit
from policies.world.model import FLIGHT, PAPER, Model
from policies.world.scenario import ScenarioError, from_dict, load

FLIGHT_MICRO = {
    "uav__battery_units": 16,
    "iot__p": [0.1, 0.9, 0.3],
    "flight": {"altitude_m": 3.0},
    "vehicle": {"acceleration_mps2": 15.0, "descent_mps": 3.0, "land_speed_mps": 1.5, "handover_m": 1.0,
                "rearm_s": 0.5, "slack_s": 0.5, "disarm_s": 1.0},
}


@pytest.fixture(scope="module")
def flight_micro(micro):
    return micro(**FLIGHT_MICRO)


def dense(model: Model, policy):
    """P and r of the policy's chain, written out state by state from the world's rules."""
    n, sc = model.n_states, model.scenario
    P, r = np.zeros((n, n)), np.zeros(n)
    for g in range(model.G):
        for e in range(model.E + 1):
            s, a = model.flying(g, e), int(policy[g, e])
            affordable = e - sc.uav.energy_cost[a] >= model.reserve[(g + sc.advance[a]) % model.G]
            if affordable and model.deciding[g, e]:
                g2, e2 = (g + sc.advance[a]) % model.G, e - sc.uav.energy_cost[a]
                P[s, model.flying(g2, e2)] = 1.0
                r[s] = model.flying_reward[g, a]
            else:
                P[s, model.leave_next[g]] = 1.0
        ch = model.charging(g)
        P[ch, ch] = 1.0 - 1.0 / sc.z
        P[ch, model.resume_state[g]] += 1.0 / sc.z
    for s, nxt in zip(*model.chain[:2], strict=True):
        P[s, nxt] = 1.0
    return P, r


def test_paper_world_keeps_its_states_and_figures(paper):
    m = Model(paper, PAPER)
    assert m.n_states == paper.G * (paper.E + 1) + paper.G
    assert exact_figures(paper, fixed_speed(paper, 0), PAPER).gain == pytest.approx(15.5493, abs=5e-5)


def test_time_away_and_reserve_on_paper(paper):
    fa = flight_away(paper)
    m = Model(paper, FLIGHT)
    assert (fa.out_slots >= 1).all() and (fa.back_slots >= 1).all()
    # The station is in the middle of the square: corners are farther than edge middles.
    assert fa.reserve[11] > fa.reserve[6] and fa.return_energy[11] < fa.return_energy[6]
    for leg in fa.legs:
        assert leg.fly_out_s + leg.land_s + paper.vehicle.disarm_s <= (leg.out_slots - 0.5) * paper.uav.slot_s
        assert leg.land_command_s >= leg.fly_out_s
    # Nothing reachable leaves with less than its reserve: every leaving state has e >= reserve[g].
    best = solve_average(m).policy
    sim_states = {m.start_state}
    frontier = [m.start_state]
    while frontier:
        s = frontier.pop()
        if s >= m.n_flying:
            continue
        g, e = divmod(s, m.E + 1)
        nxt = int(m.flying_next[g, e, best[g, e]])
        if nxt >= m.n_flying:
            assert e >= m.reserve[g], (g, e)
            nxt = int(m.return_state[g])
        if nxt not in sim_states:
            sim_states.add(nxt)
            frontier.append(nxt)


def test_transit_plans_start_and_end_where_they_say(paper):
    plan = out_transit(paper, 3, 15.0)
    (n, e, h), (vn, _, _) = plan.at(0.0)
    assert (n, e, h) == pytest.approx((17.5, 0.0, 20.0))
    assert vn == pytest.approx(15.0)
    end, velocity = plan.at(plan.duration_s)
    assert end == pytest.approx((30.0, 30.0, paper.vehicle.handover_m))
    assert velocity == pytest.approx((0.0, 0.0, 0.0), abs=1e-9)
    back = back_transit(paper, 3)
    assert back.at(back.duration_s)[0] == pytest.approx((17.5, 0.0, 20.0))


def test_solvers_agree_on_a_flight_world(flight_micro):
    m = Model(flight_micro, FLIGHT)
    assert m.n_states > m.n_flying + m.G  # it has deterministic away states
    avg, rvi = solve_average(m), relative_value_iteration(m)
    assert rvi.gain == pytest.approx(avg.gain, rel=1e-8)
    disc, vi = solve_discounted(m), value_iteration(m)
    assert vi.values == pytest.approx(disc.values, abs=1e-8)
    assert np.array_equal(vi.policy, disc.policy)


@pytest.mark.parametrize("level", [0, 1, "optimum"])
def test_exact_evaluation_matches_a_dense_chain(flight_micro, level):
    m = Model(flight_micro, FLIGHT)
    policy = solve_average(m).policy if level == "optimum" else fixed_speed(flight_micro, level)
    P, r = dense(m, policy)
    gamma = flight_micro.gamma
    values = np.linalg.solve(np.eye(m.n_states) - gamma * P, r)
    assert discounted_values(m, policy, gamma) == pytest.approx(values, abs=1e-9)
    # Long-run gain from the start: the distribution after many steps of the (aperiodic) lazy chain.
    lazy = 0.5 * (P + np.eye(m.n_states))
    for _ in range(30):  # 2^30 steps
        lazy = lazy @ lazy
    limit = lazy[m.start_state]
    assert exact_figures(flight_micro, policy, FLIGHT).gain == pytest.approx(float(limit @ r), rel=1e-6)


def test_monte_carlo_covers_the_exact_gain_on_paper(paper):
    policy = solve_average(Model(paper, FLIGHT)).policy
    exact = exact_figures(paper, policy, FLIGHT).gain
    mc = monte_carlo(paper, policy, slots=40_000, runs=24, seed=5, world=FLIGHT)
    assert mc.ci_low <= exact <= mc.ci_high
    assert abs(mc.gain - exact) < 0.01 * exact


def test_vehicle_keys_are_validated(micro_data):
    d = micro_data(vehicle={"acceleration": 3.0})
    with pytest.raises(ScenarioError, match=r"vehicle\.acceleration: unknown key"):
        from_dict(d, source="s.toml")
    with pytest.raises(ScenarioError, match=r"s\.toml: vehicle\.climb_mps: expected a positive value"):
        from_dict(micro_data(vehicle={"climb_mps": -1.0}), source="s.toml")
    with pytest.raises(ScenarioError, match=r"iot\.radio_range_m: expected a positive value"):
        from_dict(micro_data(iot__radio_range_m=0), source="s.toml")
    # A key at its default is the same world.
    stated = from_dict(micro_data(vehicle={"climb_mps": 3.0}))
    assert stated.fingerprint() == from_dict(micro_data()).fingerprint()


def test_artifacts_record_their_world_and_export_refuses_another(tmp_path, tiny, capsys):
    art = write_artifact(tmp_path / "a", tiny, fixed_speed(tiny, 0), algorithm="fixed-speed",
                         objective="average", hyperparameters={}, steps=None, seed=None, world=PAPER)
    assert read_artifact(art).world == PAPER
    table = str(tmp_path / "t.json")
    assert main(["export", str(art), "--format", "table", "--out", table, "--world", "flight"]) == 2
    assert "made in the paper world, not the flight world" in capsys.readouterr().err
    paper = load("paper")
    assert main(["solve", "paper", "--objective", "average", "--out", str(tmp_path / "f"), "--json"]) == 0
    capsys.readouterr()
    made = read_artifact(tmp_path / "f", paper)
    assert made.world == FLIGHT
    assert made.manifest["figures"]["gain"] == pytest.approx(solve_average(Model(paper, FLIGHT)).gain)
