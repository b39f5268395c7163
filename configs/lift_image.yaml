# The paper's kind of policy on CPU at small scale (#37): Lift's B3 policies see both cameras
# (agentview and the wrist, 84 x 84, rendered from the recorded states) and the hand's pose and
# gripper, not the object's pose; the small CNN encoders and the w32 sample recipe.
#   make all CONFIG=configs/lift_image.yaml
# train_steps: chosen on the development seed 1000 (benchmarks/results/lift_image_6000, one training,
#   snapshots at 2000 / 4000 / 6000 steps on 20 episodes); the test seed's three policies are the
#   result (docs/cameras.md).
tasks: [lift]
results_dir: results/lift_image
figures_dir: figures/lift_image

policy:
  datasets: [B3]
  seeds: [0, 1, 2]
  params:
    observations: image
    obs_keys: [robot0_eef_pos, robot0_eef_quat, robot0_gripper_qpos]
    train_steps: 6000
