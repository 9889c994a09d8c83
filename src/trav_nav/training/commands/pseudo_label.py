"""`trav_nav pseudo-label`: see :mod:`trav_nav.training.pipeline`."""

from . import make

add_arguments, run = make("pseudo-label")
