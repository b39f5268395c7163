# The camera path in a few minutes: Lift demos rendered from two cameras, an image policy on B3
# trained a few steps and rolled out with its cameras rendered (tests/workflow/test_camera_workflow.py).
tasks: [lift]
results_dir: results/smoke_images
figures_dir: figures/smoke_images

demos:
  source: scripted
  n_demos: 4
  seed: 0

datasets:
  names: [B3]

images:
  size: 40

policy:
  datasets: [B3]
  seeds: [0]
  params:
    observations: image
    obs_keys: [robot0_eef_pos, robot0_eef_quat, robot0_gripper_qpos]
    crop_size: 36
    train_steps: 6
    batch_size: 8
    checkpoint_every: 0
    down_dims: [16, 32]
    log_every: 2
  episodes: 2
  eval_workers: 1
  eval_max_steps: 16
