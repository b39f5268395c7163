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

# The paper's policy (Chi et al. 2023 low-dim CNN). config.yaml is read first: its Can training
# length is overridden here.
policy:
  datasets: null          # a policy for each of its datasets (config.yaml trains only A and B)
  params: {preset: paper}
  tasks:
    can: {params: {train_steps: 500000}}
