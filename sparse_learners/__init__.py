"""Tabular multiagent Q-learning for PettingZoo ParallelEnvs: independent learners, MDP
(joint-action) learners and Kok & Vlassis' sparse tabular Q-learning."""

from sparse_learners.learners import IndependentLearners, MDPLearners, SparseTabularLearners, TabularLearners

__all__ = ["IndependentLearners", "MDPLearners", "SparseTabularLearners", "TabularLearners"]
