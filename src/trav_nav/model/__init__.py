"""The recognition network (ESPNetv2-based SSM + TEM) and the model bundle that deploys it.

- :mod:`trav_nav.model.network`: :class:`TravNet`, :class:`NetOutput`, :class:`DeployModel`
- :mod:`trav_nav.model.bundle`: :func:`save_bundle`, :func:`load_bundle`, :class:`ModelBundle`
"""
