"""Baselines of the paper's "Performance of TEM" table: Kim et al. and 4-class semantic segmentation."""
