# Defaults of the manual-annotation-free training (`trav_nav build-model` and its steps).
# Override any key on the command line: --set ssm.fit.epochs=2 --set device=cuda
# Each step saves the resolved configuration as <work_dir>/config.<step>.yaml.
#
# Budget (this 2-core CPU, DESIGN.md costs: ~0.26 s per 240x128 training image at s=2.0,
# ~0.15 s per 480x256 inference): `make model` from nothing with these settings took 27 min
# (1592 s: data 67, source models 646, pseudo-labels 109, SSM 361, masks 15, TEM 362, calibration
# 30 s) on a machine doing little else, and gave the committed bundle bit for bit; other work on the
# 2 cores stretches the training steps.

work_dir: build/model_run        # all intermediate outputs
device: cpu                      # cpu | cuda | cuda:N (multi-GPU: torchrun --nproc_per_node=N)
threads: 2                       # torch CPU threads (0 = torch default)
seed: 0
input_width: 480                 # network input of the bundle [px]; training crops keep this pixel scale
input_height: 256
scale: 2.0                       # ESPNetv2 width scale s
tem_kernel: 3                    # TEM conv kernel (paper: 3; authors' deployed model: 1)

simulate:                        # stand-in data from the simulator (`trav_nav simulate-data`)
  greenhouse_seed: 0             # the same house for A and B
  target_frames: 400             # unlabeled Greenhouse A images (SSM training + calibration)
  source_frames: 200             # labelled images per source domain
  source_seed: 1
  camera_width: 640              # recorded camera [px]
  camera_height: 480
  traversal_rate: 2.0            # camera rate of the recorded traversal of Greenhouse B [Hz] (2: ~300 frames)
  traversal_max_time: 0.0        # stop the traversal after this much sim time [s] (0 = the whole traversal)

sources:
  domains: [camvid, cityscapes, freiburg_forest]
  roots: {}                      # domain -> dataset folder; default <work_dir>/data/sources/<domain>
  label_formats: {}              # camvid: colour|segnet11, cityscapes: labelIds|trainIds
  split: train
  limit: 0                       # images per dataset (0 = all)
  val_fraction: 0.1
  fit:
    epochs: 15                   # 4 epochs of 80 images left the held-out CE near chance (1.1-1.3)
    batch_size: 8
    lr: 1.0e-3                   # Adam, constant
    weight_decay: 1.0e-5
    crop_width: 240              # random crops of the 480x256 images [px]
    crop_height: 128
    hflip: true
    patience: 4
    max_steps_per_epoch: 0
    class_weight_max: 0.0        # cap of the ENet class weights (0 = none)

pseudo_labels:
  target: ""                     # target images: a recording folder or an image folder; default <work_dir>/data/greenhouse_A
  mode: majority                 # majority | unanimous (disagreement -> ignored)
  heldout_fraction: 0.15         # images kept out of SSM training for P(z_o | l)
  batch_size: 4

ssm:
  init_from: camvid              # source model whose weights start the SSM ("" = random init)
  fit:
    epochs: 16                   # with 400 target images the best held-out loss came at epoch 11 (the best epoch is kept)
    batch_size: 8
    lr: 5.0e-4                   # Adam, constant (paper: 5e-5 for 200 epochs at batch 64)
    weight_decay: 1.0e-5
    crop_width: 240
    crop_height: 128
    hflip: true
    patience: 3
    max_steps_per_epoch: 0
    class_weight_max: 2.0        # cap of the ENet weights: ~2 % 'artificial' pseudo-labels got 7.4 and leaves became artificial

masks:
  recording: ""                  # traversal recording; default <work_dir>/data/greenhouse_B
  trajectory: ""                 # optional TUM file of base_link (e.g. RTAB-Map) replacing base_poses.txt
  voxel_size: 0.05               # [m]
  body_length: 0.60              # [m] robot body box along base_link x
  body_width: 0.50               # [m] along y
  body_z_min: 0.05               # [m] above base_link: keeps the floor out of the masks
  body_z_max: 1.10               # [m]
  body_x_offset: 0.0             # [m] box centre ahead of base_link
  sweep_step: 0.025              # [m] trajectory resampling
  max_range: 6.0                 # [m]
  map_pixel_stride: 1            # 1 = every pixel (larger strides miss thin leaves)

tem:
  epochs: 120                    # paper: 200; the LR cycle is scaled by 120/200 (60 epochs: held-out loss still falling at 57)
  batch_size: 8
  lr: 5.0e-5                     # paper: 5e-5, cyclical x10 (Adam)
  lr_factor: 10.0
  lr_up_epochs: 6.0              # paper: 10 of 200 epochs
  lr_down_epochs: 12.0           # paper: 20 of 200 epochs
  patience: 25
  heldout_fraction: 0.2          # frames (in blocks) for early stopping and c
  heldout_block: 10
  crop_width: 240                # random crops of the cached 480x256 features [px]
  crop_height: 128
  unlabeled: plant               # unlabeled pixels of the PU loss, c and P(z_tau|tau): all (paper) | plant (only the SSM's plant
                                 # pixels; the rest ignored). plant: map frees 65 % of stem voxel-frames instead of 89 % (README)

calibration:
  prior: 1.0                     # Laplace prior (counts per cell) of both likelihood tables

bundle:
  path: models/trav_nav_default.bundle
  threshold: 0.75                # normalised traversability above which a plant pixel is traversable
  report: models/trav_nav_default.report.json
