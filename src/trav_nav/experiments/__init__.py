"""Experiments and evaluation: closed-loop trials, the map threshold, unseen objects, subgoal
trials with move_base, the paper's TEM table with its baselines, metrics and the test set."""
