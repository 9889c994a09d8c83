"""`trav_nav simulate-data`: see :mod:`trav_nav.training.pipeline`."""

from .pipeline_steps import make

add_arguments, run = make("simulate-data")
