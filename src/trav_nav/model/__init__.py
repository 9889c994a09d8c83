"""The recognition network (ESPNetv2-based SSM + TEM) and the model bundle that deploys it.

- :mod:`trav_nav.model.network`: :class:`TravNet`, :class:`NetOutput`, :class:`DeployModel`
- :mod:`trav_nav.model.bundle`: :func:`save_bundle`, :func:`load_bundle`, :class:`ModelBundle`
- :mod:`trav_nav.model.runtime`: CPU inference settings (heap, BLAS threads, batch-norm folding)
- :mod:`trav_nav.model.compiled`: the network compiled ahead of time for the machine (runtime "aoti")
"""
