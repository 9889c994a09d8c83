# The bundle models/trav_nav_pn.bundle: the TEM trained against the drive's known negatives (README:
# "The TEM against the drive's known negatives"). `make model MODEL_ARGS="--config
# config/training_pn.yaml"` reproduces it from nothing; every setting not named here is
# config/training.yaml's.
work_dir: build/model_run_pn     # its own folder: the default bundle's run stays as it was

tem:
  negatives: standing            # the masks step's known negatives (columns standing on the floor the body never swept)
  loss: pn                       # mask pixels against those negatives, the unlabelled pixels left out; c = 1

calibration:
  negative_share: 0.5            # half of P(z_tau | tau=0) from the known negatives (chosen on house 1, both dates)

bundle:
  path: models/trav_nav_pn.bundle
