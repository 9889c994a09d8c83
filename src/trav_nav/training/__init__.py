"""Recordings and images -> model bundle: source models, pseudo-labels, SSM, masks, TEM,
calibration, the pipeline and its warnings. No simulator and no command line here."""
