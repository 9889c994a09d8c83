"""`trav_nav build-model`: see :mod:`trav_nav.training.pipeline`."""

from .pipeline_steps import make

add_arguments, run = make("build-model")
