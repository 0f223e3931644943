"""The Q-learning pieces: encoding, table, policy file, residual, reward, training and resume."""

from __future__ import annotations

import json

import numpy as np
import pytest

from skills.apps import training
from skills.errors import ConfigError
from skills.rl.actions import N_ACTIONS, action_vector
from skills.rl.encoding import N_STATES, at_edge, belief, encode, index, state_of
from skills.rl.qtable import hand_made_table, load_policy, new_table, save_policy
from skills.rl.residual import combine, reward, visual_action
from skills.teach_data import load_teach


@pytest.mark.parametrize(
    "wrench, state",
    [
        ([0, 0, 0, 0, 0, 0], (0, 0, 0, 0, 0, 0)),
        ([4.1, -4.1, 3.9, 0.41, -0.41, 0.39], (1, -1, 0, 1, -1, 0)),
        ([0, 0, -25, 0, 1.2, 0], (0, 0, -1, 0, 1, 0)),
    ],
)
def test_encoding_uses_the_papers_thresholds(wrench, state):
    assert encode(np.array(wrench, float), 4.0, 0.4) == state


def test_every_state_has_its_own_row():
    rows = {index(state_of(r)) for r in range(N_STATES)}
    assert rows == set(range(N_STATES))


def test_belief_is_a_moment_over_its_threshold_under_an_axial_push():
    assert not belief((0, 0, -1, 0, 0, 0))
    assert belief((0, 0, -1, 0, 1, 0))
    assert belief((0, 0, 1, -1, 0, 0))
    # a moment with nothing pushing back along the axis: a side wall, or the estimate's error
    assert not belief((0, 0, 0, 0, 1, 0))
    assert not belief((1, 0, 0, 1, 0, 1))


def test_the_moment_about_the_edge_drops_the_lateral_forces_lever():
    """A lateral force on the edge makes a moment at the tool point, none about the edge; a
    push on one end of the edge makes the same moment about both."""
    h = 0.068
    edge = np.array([0.0, 0.0, h])
    lateral = np.array([2.0, 0.0, 0.0, 0.0, 2.0 * h, 0.0])  # 2 N along x, applied at the edge
    assert at_edge(lateral, edge)[3:] == pytest.approx([0.0, 0.0, 0.0])
    x = 0.011  # 25 N up at the end of a 22 mm edge: My = -x Fz about either point
    end = np.array([0.0, 0.0, -25.0, 0.0, 25.0 * x, 0.0])
    assert at_edge(end, edge)[3:] == pytest.approx(end[3:])
    # a grip off the edge's centre moves the point: Fz at it has no moment about it
    off = np.array([-0.03, 0.0, h])
    push = np.array([0.0, 0.0, -25.0, *np.cross(off, [0.0, 0.0, -25.0])])
    assert at_edge(push, off)[3:] == pytest.approx([0.0, 0.0, 0.0])


def test_actions_are_plus_minus_lambda_on_x_y_z():
    vectors = np.array([action_vector(a, 0.002) for a in range(N_ACTIONS)])
    np.testing.assert_allclose(np.abs(vectors).sum(axis=1), 0.002)
    np.testing.assert_allclose(vectors.sum(axis=0), 0.0)


def test_residual_and_reward_are_the_papers():
    u_h = visual_action(np.array([0.001, -0.002, 0.01, 0.1, 0, 0]), (1, 1, 0.3, 0, 0, 0))
    np.testing.assert_allclose(u_h, [-0.001, 0.002, -0.003, 0, 0, 0])
    np.testing.assert_allclose(combine(u_h, np.ones(6), 0.5), 0.5 * u_h + 0.5)
    assert reward(True, False, 0.001, 3, 10, 150) == 1.0
    assert reward(False, True, 0.001, 3, 10, 150) == -2.0
    assert reward(False, False, 0.001, 3, 10, 150) == pytest.approx(1 - 0.15 - 0.3)


def test_bellman_update(ram_cell):
    table = new_table(ram_cell, "test")
    s, s2 = (0, 0, -1, 0, 1, 0), (0, 0, 0, 0, 0, 0)
    table.q[index(s2)] = [0, 2.0, 0, 0, 0, 0]
    td = table.update(s, 3, 1.0, s2, False, 0.5, 0.9)
    assert td == pytest.approx(1.0 + 0.9 * 2.0)
    assert table.q[index(s), 3] == pytest.approx(0.5 * 2.8)
    table.update(s, 3, -2.0, s2, True, 1.0, 0.9)
    assert table.q[index(s), 3] == -2.0


def test_policy_file_round_trips(ram_cell, tmp_path):
    table = hand_made_table(ram_cell)
    path = save_policy(table, tmp_path / "p.json")
    loaded = load_policy(path, ram_cell)
    np.testing.assert_array_equal(loaded.q, table.q)
    assert loaded.made_by == table.made_by


def test_policy_file_refuses_another_cell(ram_cell, ssd_cell, tmp_path):
    path = save_policy(hand_made_table(ram_cell), tmp_path / "p.json")
    with pytest.raises(ConfigError, match="made for cell 'ram', not 'ssd'"):
        load_policy(path, ssd_cell)


@pytest.mark.parametrize(
    "edit, message",
    [
        (lambda d: d.update(version=99), "not a policy file of version"),
        (lambda d: d["encoding"].update(force_threshold=5.0), "thresholds"),
        (lambda d: d["actions"].update(step=0.001), "action size"),
        (lambda d: d["actions"].update(names=["+x"]), "action set"),
        (lambda d: d.update(q=[[0.0]]), "table is"),
        (lambda d: d.pop("q"), "malformed"),
    ],
    ids=["version", "thresholds", "step", "actions", "shape", "missing"],
)
def test_policy_file_errors(ram_cell, tmp_path, edit, message):
    path = save_policy(hand_made_table(ram_cell), tmp_path / "p.json")
    doc = json.loads(path.read_text())
    edit(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(ConfigError, match=message):
        load_policy(path, ram_cell)


def test_missing_policy_names_the_command(ram_cell, tmp_path):
    with pytest.raises(ConfigError, match="tools/train.py"):
        load_policy(tmp_path / "none.json", ram_cell)


@pytest.mark.sim
def test_interrupted_training_resumes_to_the_same_table(ram_cell, tmp_path, monkeypatch):
    monkeypatch.setattr(training, "CHECKPOINT_EVERY", 2)
    teach = load_teach(ram_cell)
    quiet = lambda *a: None  # noqa: E731
    whole, _, _ = training.train(ram_cell, teach, 4, 3, 7, tmp_path / "a.json", quiet)
    # The same run stopped after 2 episodes (its checkpoint), then started again.
    training.train(ram_cell, teach, 2, 3, 7, tmp_path / "b.json", quiet)
    resumed, history, _ = training.train(ram_cell, teach, 4, 3, 7, tmp_path / "b.json", quiet)
    assert len(history) == 4
    np.testing.assert_array_equal(resumed.q, whole.q)
    assert np.abs(whole.q).sum() > 0  # it learned something


def test_step_cost_reward_makes_every_step_cost():
    paper = reward(False, False, 0.001, 3, 10, 150, "paper")
    step_cost = reward(False, False, 0.001, 3, 10, 150, "step-cost")
    assert paper > 0 > step_cost
    assert paper - step_cost == pytest.approx(1.0)
    assert reward(True, False, 0.0, 3, 10, 150, "step-cost") == 1.0
