"""`trav_nav train-tem`: see :mod:`trav_nav.training.pipeline`."""

from . import make

add_arguments, run = make("train-tem")
