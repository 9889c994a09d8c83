"""`trav_nav pseudo-label`: see :mod:`trav_nav.training.pipeline`."""

from .pipeline_steps import make

add_arguments, run = make("pseudo-label")
