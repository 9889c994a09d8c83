"""Shared ground: camera model, geometry, classes and simulator parts, atomic files, constants.

Every other layer may import this one; it imports no other part of trav_nav.
"""
