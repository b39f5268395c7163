# The paper's sizes: Robomimic PH low-dim demonstrations (200 per task) downloaded from the
# official hosts. Needs network access (docs/experts.md, "Sources and format").
tasks: [lift, can, square, tool_hang, transport]
results_dir: results/paper
figures_dir: figures/paper

demos:
  source: robomimic
  robomimic:
    version: v1.5

datasets:
  # no expansion datasets: re-recording salient intervals needs the scripted expert
  names: [A1, A2, A3, B1, B2, B3, B2_no_agile, B2_no_precise]

# The paper's policy: Chi et al. (2023)'s CNN Diffusion Policy seeing a third-view and a wrist
# camera (ResNet-18 encoders, docs/cameras.md) and the hand's pose and gripper; the cameras of
# Robomimic's image datasets per task. config.yaml is read first: its Can training length is
# overridden here. For the low-dim policy of the paper's sizes: params {preset: paper} alone.
images:
  size: 84

policy:
  datasets: null          # a policy for each of its datasets (config.yaml trains only A and B)
  params:
    preset: paper
    observations: image
    image_encoder: resnet18
    cameras: [agentview, robot0_eye_in_hand]
    obs_keys: [robot0_eef_pos, robot0_eef_quat, robot0_gripper_qpos]
    batch_size: 64
  tasks:
    can: {params: {train_steps: 500000}}
    tool_hang: {params: {cameras: [sideview, robot0_eye_in_hand]}}
    transport: {params: {cameras: [shouldercamera0, shouldercamera1, robot0_eye_in_hand, robot1_eye_in_hand]}}
