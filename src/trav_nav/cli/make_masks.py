"""`trav_nav make-masks`: see :mod:`trav_nav.training.pipeline`."""

from .pipeline_steps import make

add_arguments, run = make("make-masks")
