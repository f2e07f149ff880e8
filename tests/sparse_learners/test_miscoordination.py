"""Independent learners miscoordinate where joint-action learners do not: Claus &
Boutilier's penalty game.

Two agents, three actions each, common payoff (the global reward)

            b=0   b=1   b=2
    a=0  [  10,    0,  -30 ]
    a=1  [   0,    2,    0 ]
    a=2  [ -30,    0,   10 ]

split equally into local rewards. The optima are (0, 0) and (2, 2) (payoff 10); (1, 1)
(payoff 2) is the "safe" equilibrium.

Why independent learners (IL) fail, and why it is not seed luck: an IL's ``Q_i(a_i)``
averages its local reward over the *other* agent's behaviour, which keeps exploring. With
epsilon-greedy exploration at epsilon = 0.8 every action of the partner has probability at
least epsilon / 3 = 0.27, whatever the partner's greedy action, so (local rewards, half the
payoff)

    E[r | a_i = 1] - E[r | a_i = 0] = p_1 + 15 p_2 - 5 p_0 >= 15 * 0.27 - 5 * (1 - 2 * 0.27) > 1.7

and the same for action 2 by symmetry: action 1 is every IL's best response to any
exploring partner, so both greedy policies end at (1, 1), payoff 2. The step size alpha =
0.03 keeps the noise of the averaged values (standard deviation about 0.6 for the
penalised actions) well below that margin, and 1,000 episodes are many times the
averaging window. With Boltzmann exploration at T = 10 the values of a few units apart
give every action a probability above 1/4, the same situation. (At low temperatures the
outcome depends on which joint action is tried first: that would be seed luck.)

Joint-action learners (MDP, or sparse learners coordinating in the game's state) learn
``Q(a_0, a_1)`` of each joint action from a deterministic reward, independent of how
often it is tried, so their greedy joint action is an optimum for every seed. In the
two-step chain the sparse learner is uncoordinated in the first state and backs the joint
value up by Eq. 6 (equal shares): ``Q_i(s_0, a) -> gamma * 10 / 2`` for every action.
"""

import numpy as np
import pytest
from sparse_helpers import TableEnv

from sparse_learners import IndependentLearners, MDPLearners, SparseTabularLearners

PAYOFF = np.array([[10.0, 0.0, -30.0], [0.0, 2.0, 0.0], [-30.0, 0.0, 10.0]])
OPTIMUM = 10.0
SEEDS = range(5)
EXPLORATION = {
    "epsilon_greedy": {"exploration": "epsilon_greedy", "epsilon": 0.8},
    "boltzmann": {"temperature": 10.0},
}
ALPHA, GAMMA, EPISODES = 0.03, 0.9, 1000


def penalty_game(s, actions):
    """One step: the game, terminated."""
    r = PAYOFF[actions] / 2
    return 0, (r, r), True


def chain(s, actions):
    """State 0 (no reward, any actions) -> state 1 (the game, terminated)."""
    if s == 0:
        return 1, (0.0, 0.0), False
    r = PAYOFF[actions] / 2
    return 0, (r, r), True


def in_game_state(state):
    return bool(state[0] == 1)


def train(kind, env_fn, exploration, seed):
    env = TableEnv(2, [3, 3], env_fn)
    params = dict(alpha=ALPHA, gamma=GAMMA, seed=seed, **EXPLORATION[exploration])
    if kind == "il":
        learner = IndependentLearners(env, **params)
    elif kind == "mdp":
        learner = MDPLearners(env, **params)
    elif kind == "sparse_always":
        learner = SparseTabularLearners(env, coordinated=lambda s: True, **params)
    else:
        learner = SparseTabularLearners(env, coordinated=in_game_state, **params)
    learner.learn(env, EPISODES, backend="python")
    return learner, env


def greedy_payoff(learner, game_state):
    o = {a: np.array([game_state]) for a in learner.agents}
    action = learner.act(o, np.array([game_state]))
    return PAYOFF[action["agent_0"], action["agent_1"]]


@pytest.mark.parametrize("exploration", list(EXPLORATION))
@pytest.mark.parametrize("env_fn,game_state", [(penalty_game, 0), (chain, 1)], ids=["one_step", "chain"])
def test_independent_learners_miscoordinate(exploration, env_fn, game_state):
    payoffs, returns = [], []
    for seed in SEEDS:
        learner, env = train("il", env_fn, exploration, seed)
        payoffs.append(greedy_payoff(learner, game_state))
        returns.append(learner.evaluate(env, episodes=3)["mean_return"])
    # the safe joint action (1, 1), 8 below the optimum, for (at least) all seeds but one;
    # the argument above predicts all of them
    assert payoffs.count(2.0) >= len(payoffs) - 1, payoffs
    assert sum(r <= OPTIMUM - 8 for r in returns) >= len(returns) - 1, returns


@pytest.mark.parametrize("exploration", list(EXPLORATION))
@pytest.mark.parametrize("kind,env_fn,game_state", [
    ("mdp", penalty_game, 0), ("sparse_always", penalty_game, 0),
    ("mdp", chain, 1), ("sparse_partial", chain, 1),
])
def test_joint_learners_coordinate(kind, env_fn, game_state, exploration):
    for seed in SEEDS:
        learner, env = train(kind, env_fn, exploration, seed)
        assert greedy_payoff(learner, game_state) == OPTIMUM, seed
        assert learner.evaluate(env, episodes=3)["mean_return"] == OPTIMUM
        if kind == "sparse_partial":
            # uncoordinated first state: the joint optimum backed up with equal shares
            first = learner.values({a: np.array([0]) for a in learner.agents}, np.array([0]))
            assert set(first) == {"agent_0", "agent_1"}
            for v in first.values():
                assert np.allclose(v, GAMMA * OPTIMUM / 2, atol=0.05), v
            assert learner.n_values == 3 + 3 + 9
