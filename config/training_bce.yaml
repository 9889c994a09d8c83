# The paper's TEM training: the PU loss with SCAR's c (unlabelled pixels as s = 0, output / c), no
# known negatives, P(z_tau | tau=0) from the unmasked pixels alone (README: "The pn bundle: the
# default since 2026-12-24").
# `make model MODEL_ARGS="--config config/training_bce.yaml"` trains it from nothing into
# build/model_run_bce/trav_nav_bce.bundle (models/trav_nav_bce.bundle, the default bundle until
# 2026-12-24, was trained with older code and is not what this gives); every setting not named
# here is config/training.yaml's.
work_dir: build/model_run_bce    # its own folder: the default bundle's run stays as it was

tem:
  negatives: none                # the paper: no known negatives
  loss: bce                      # unlabelled pixels as s = 0, then c

calibration:
  negative_share: 0.0            # P(z_tau | tau=0): every counted unmasked pixel, as the paper

bundle:
  path: build/model_run_bce/trav_nav_bce.bundle
