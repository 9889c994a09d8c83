"""`trav_nav train-sources`: see :mod:`trav_nav.training.pipeline`."""

from . import make

add_arguments, run = make("train-sources")
