"""Datasets on disk: recorded traversals (folder format) and image/label sets."""
