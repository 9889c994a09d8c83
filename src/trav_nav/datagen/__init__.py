"""The simulator's data on disk: training data (source stand-ins, target views), recorded
traversals, sampled frames and the contact sheet. The simulator itself (:mod:`trav_nav.sim`)
writes no files."""
