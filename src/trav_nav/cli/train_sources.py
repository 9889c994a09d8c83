"""`trav_nav train-sources`: see :mod:`trav_nav.training.pipeline`."""

from .pipeline_steps import make

add_arguments, run = make("train-sources")
