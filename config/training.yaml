# Settings of the manual-annotation-free training (`trav_nav build-model` and its steps).
# Every key is a field of trav_nav.training.config.TrainingConfig, whose defaults are these values
# (test_training_config checks that they agree); an unknown key or a value of the wrong type is an error.
# Override any key on the command line: --set ssm.fit.epochs=2 --set device=cuda
# Each step saves the resolved configuration as <work_dir>/config.<step>.yaml.

work_dir: build/model_run        # all intermediate outputs
device: cpu                      # cpu | cuda | cuda:N (multi-GPU: torchrun --nproc_per_node=N)
threads: 2                       # torch CPU threads (0 = torch default)
seed: 0                          # seeds all training randomness; each step adds its own offset
input_width: 480                 # network input of the bundle [px]; training crops keep this pixel scale
input_height: 256
scale: 2.0                       # ESPNetv2 width scale s
tem_kernel: 3                    # TEM conv kernel: 3 (paper) | 1 (authors' deployed model)

simulate:                        # stand-in data from the simulator (`trav_nav simulate-data`)
  greenhouse_seed: 0             # the same house for A and B
  target_frames: 400             # unlabeled random views of Greenhouse A (SSM training + calibration)
  target_looks: 1                # looks of Greenhouse A the target views are spread over: the default, then looks 1, 2, ...
                                 # (floor, soil, paints, plant hue, light; 1 = the default look only)
  source_frames: 200             # labelled images per source domain
  source_scenes: 1               # scenes per source domain: its own, then others with another layout, light and ground
  source_seed: 1                 # scene seed of the first source domain (+1 per further domain)
  camera_width: 640              # recorded camera [px]
  camera_height: 480
  traversal_rate: 2.0            # camera rate of the recorded traversal of Greenhouse B [Hz]
  traversal_max_time: 0.0        # stop the traversal after this much sim time [s] (0 = the whole traversal)
  extra_traversals: []           # further dates of the house driven the same way, each data/traversal_<date> (e.g. [A]);
                                 # with masks.recording unset they are drives of the TEM too ([] = B's drive only)

drive:                           # a robot's own drive as the training data (`trav_nav build-model --bag`)
  bag: ""                        # rosbag of the drive: its frames are the target images and the traversal ("" = simulate)
  rgb_topic: /camera/rgb/image_raw
  depth_topic: /camera/depth_registered/image_raw   # registered to the RGB camera (16UC1 mm or 32FC1 m)
  camera_info_topic: /camera/rgb/camera_info
  map_frame: odom                # fixed frame of the trajectory (odom, or map)
  base_frame: base_link
  max_dt: 0.03                   # most RGB / depth stamp difference of a pair [s]
  every: 1                       # keep every n-th RGB-D pair

sources:                         # labelled source datasets, one model each (`trav_nav train-sources`)
  domains: [camvid, cityscapes, freiburg_forest]
  roots: {}                      # domain -> dataset folder; default <work_dir>/data/sources/<domain>
  label_formats: {}              # camvid: colour|segnet11, cityscapes: labelIds|trainIds (default: the first)
  split: train
  limit: 0                       # images per dataset (0 = all)
  val_fraction: 0.1              # images held out for early stopping and the best epoch
  fit:
    epochs: 15                   # most epochs; the epoch with the best held-out loss is kept
    batch_size: 8
    lr: 1.0e-3                   # Adam, constant
    weight_decay: 1.0e-5
    crop_width: 240              # random crops of the 480x256 images [px]
    crop_height: 128
    hflip: true                  # flip half of the crops horizontally
    patience: 4                  # stop after this many epochs without a better held-out loss (0 = never)
    max_steps_per_epoch: 0       # 0 = the whole training set each epoch
    class_weight_max: 0.0        # cap of the ENet class weights (0 = none)
    photometric: 0.0             # camera effects on the crops, strength 0..1: exposure, white balance, contrast,
                                 # gamma, blur, noise (0 = none)

pseudo_labels:                   # the source models' vote on the target images (`trav_nav pseudo-label`)
  target: ""                     # target images: a recording folder or an image folder; default <work_dir>/data/greenhouse_A
                                 # (with drive.bag: <work_dir>/data/drive, the bag's frames)
  with_drives: false             # true: the masks' drives (Greenhouse B's traversal, simulate.extra_traversals,
                                 # masks.more_recordings) join the target images, so the SSM sees the date the TEM learns on
  mode: majority                 # majority | unanimous (disagreement -> ignored)
  heldout_fraction: 0.15         # images kept out of SSM training for P(z_o | l)
  batch_size: 4

ssm:                             # the SSM on the pseudo-labelled target images (`trav_nav train-ssm`)
  init_from: camvid              # source model whose weights start the SSM ("" = random init)
  fit:
    epochs: 16                   # most epochs; the epoch with the best held-out loss is kept
    batch_size: 8
    lr: 5.0e-4                   # Adam, constant (paper: 5e-5 for 200 epochs at batch 64)
    weight_decay: 1.0e-5
    crop_width: 240
    crop_height: 128
    hflip: true
    patience: 3
    max_steps_per_epoch: 0
    class_weight_max: 2.0        # cap of the ENet class weights: keeps a rare pseudo-label class from dominating the loss
    photometric: 0.0             # camera effects on the crops (as sources.fit.photometric)

masks:                           # traversability masks of the recorded traversal (`trav_nav make-masks`)
  recording: ""                  # traversal recording; default <work_dir>/data/greenhouse_B (drive.bag: data/drive)
  trajectory: ""                 # optional TUM file of base_link (e.g. RTAB-Map) replacing base_poses.txt
  more_recordings: []            # recording folders of further drives (other paths, dates, houses): masks_<k>/ each,
                                 # the TEM and P(z_tau|tau) learn from all drives together
  voxel_size: 0.05               # [m]
  body_length: 0.60              # [m] robot body box along base_link x
  body_width: 0.50               # [m] along y
  body_z_min: 0.05               # [m] above base_link: keeps the floor out of the masks
  body_z_max: 1.10               # [m]
  body_x_offset: 0.0             # [m] box centre ahead of base_link
  sweep_step: 0.025              # [m] trajectory resampling
  max_range: 6.0                 # [m] depth beyond this is neither mapped nor labelled
  map_pixel_stride: 1            # 1 = every pixel (larger strides miss thin leaves)

tem:                             # the TEM on frozen SSM features and the masks (`trav_nav train-tem`)
  epochs: 120                    # most epochs (paper: 200); the best held-out epoch is kept
  batch_size: 8
  lr: 5.0e-5                     # base of the cyclical schedule (paper: 5e-5, Adam)
  lr_factor: 10.0                # peak = lr x lr_factor (paper: x10)
  lr_up_epochs: 6.0              # base -> peak (paper: 10 of 200 epochs, here scaled by epochs / 200)
  lr_down_epochs: 12.0           # peak -> base (paper: 20 of 200 epochs, scaled likewise)
  patience: 25                   # stop after this many epochs without a better held-out loss (0 = never)
  heldout_fraction: 0.2          # frames (in blocks) for early stopping and c
  heldout_block: 10              # consecutive frames per block
  crop_width: 240                # random crops of the cached 480x256 features [px] (0 = whole frames)
  crop_height: 128
  unlabeled: plant               # unlabeled pixels of the PU loss, c and P(z_tau|tau): all (paper, every unmasked pixel) |
                                 # plant (only the unmasked pixels the SSM calls plant; the others are ignored)
  negatives: standing            # known negatives in the loss: none (paper) | standing (masks step: columns standing on
                                 # the floor that the body never swept, mostly stems; target 0 on the counted pixels)
  negative_weight: 20.0          # BCE weight of a known negative pixel (an unlabelled pixel weighs 1; 1 = the loss of none)
  loss: pn                       # pn (mask pixels against the known negatives, unlabelled pixels left out; needs negatives:
                                 # standing; both classes weigh the same in total, negative_weight unused; c = 1) | bce
                                 # (paper: unlabelled pixels as s = 0, output / c; config/training_bce.yaml) | nnpu
                                 # (non-negative PU risk, Kiryo et al. 2017, with tem.prior; the output is p(traversable)
                                 # itself, c = 1; no known negatives)
  prior: 0.0                     # nnpu: share of traversable pixels among the counted ones (mask + unlabelled), in (0, 1); a bce
                                 # run's report gives the prior its c implies (train_tem.implied_prior)
  nnpu_beta: 0.0                 # nnpu: how far below 0 the negative risk may go before the correction step (paper: 0)
  nnpu_gamma: 1.0                # nnpu: step factor of the correction step (paper: 1)
  photometric: 0.0               # camera effects (as ssm.fit.photometric) on copies of the traversal frames, whose features
                                 # train with the frames' masks (0 = no copies; held-out frames and calibration: no copies)
  photometric_copies: 2          # copies per frame (with photometric > 0; each is a cached feature frame, 7.9 MB)
  hidden: 0                      # 0 = the paper's TEM, one conv on the frozen SSM features; N > 0: a 1x1 conv to N channels
                                 # and a ReLU before that conv (a pixel-wise MLP: README, "The TEM's hidden layer")

calibration:                     # likelihood tables of the voxel map (`trav_nav calibrate`)
  prior: 1.0                     # Laplace prior (counts per cell) of both likelihood tables
  negative_share: 0.5            # share of the known negatives' histogram (masks step) in P(z_tau | tau=0); the rest is
                                 # that of every counted unmasked pixel (0 = the paper's; 0.5 chosen on house 1, README)
  frames: all                    # frames of P(z_tau | tau): all (every traversal frame, as before) | heldout (only the TEM's held-out
                                 # blocks, tem.heldout_fraction: frames whose pixels its weights never fitted)

bundle:                          # the model bundle (`trav_nav bundle`)
  path: ""                       # "" = the package's default bundle (trav_nav.base.constants.DEFAULT_BUNDLE_NAME)
  threshold: 0.75                # normalised traversability above which a plant pixel is traversable
  report: ""                     # training report (.json and .md); "" = beside the bundle, <name>.report.json
