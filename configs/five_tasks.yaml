# All five simulated tasks of the paper (Lift, Can, Square, Tool Hang, Transport): demonstrations,
# TSD, every dataset, the frame table and the TSD figures for each, and policies for the tasks with a
# CPU recipe: Lift, Can and Square get A1-A3 (one training seed) and B1-B3 (three), as the default
# run does, Transport B1-B3 (three; config.yaml is read first; this file sets the tasks, Square's
# recipe and which tasks are only built). One run, resumable from its cache (docs/operations.md,
# "A run over days").
#   make all CONFIG=configs/five_tasks.yaml
# Transport: config.yaml's recipe (20000 steps); this run's B3 is 42.7% on the test seed (3 seeds x
#   50 episodes, 37 CPU-min per policy), below its 50% floor (docs/studies.md, "Transport: a first
#   policy"), and trained all the same: its B2/B1 comparisons are the paper's strongest simulated
#   case. A1-A3 are left out: about 100 CPU-minutes more for comparisons the B sets already make.
# Can and Square also train the ablations B2_no_agile and B2_no_precise (three seeds each): the
#   paper's mechanism read by phase (B2_no_precise - B2, B2_no_agile - B2) on the two competent tasks
#   where the datasets separate; Lift saturates and Transport's B3 is below its floor.
# Left out of training, and why (docs/studies.md):
#   tool_hang: the Transport recipe lifts the frame and does not stand it in its mount (0/30 on the
#   development seed at 20000 steps, docs/studies.md, "Tool Hang"); no floor.
# Dataset expansion re-records salient intervals with the experts: at 100 demos about two hours
# each for Transport and Tool Hang here (docs/datasets.md, "Dataset expansion");
# --config 'datasets={expansion: {held_out_share: 0.2}}' records a fifth of that.
tasks: [lift, can, square, tool_hang, transport]
results_dir: results/five_tasks
figures_dir: figures/five_tasks

policy:
  tasks:
    # the development seed's best Square point: 6-D rotations, 10000 steps (docs/studies.md, "What the
    # policies saw"); B3 82.7% on the test seed (3 training seeds x 50 episodes)
    can: {datasets: [A1, A2, A3, B1, B2, B3, B2_no_agile, B2_no_precise]}
    square:
      params: {train_steps: 10000, rotations: rotation_6d}
      datasets: [A1, A2, A3, B1, B2, B3, B2_no_agile, B2_no_precise]
    transport: {datasets: [B1, B2, B3]}
    tool_hang: {datasets: []}
  seeds_by_dataset: {B1: [0, 1, 2], B2: [0, 1, 2], B3: [0, 1, 2], B2_no_agile: [0, 1, 2], B2_no_precise: [0, 1, 2]}
