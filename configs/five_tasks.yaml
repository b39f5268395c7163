# All five simulated tasks of the paper (Lift, Can, Square, Tool Hang, Transport): demonstrations,
# TSD, every dataset, the frame table and the TSD figures, without training (a CPU policy is not
# expected to learn Tool Hang or Transport; docs/experts.md, "The five experts"). config.yaml is read first; this
# file sets the tasks, its own output folders and no policies.
#   make all CONFIG=configs/five_tasks.yaml
# Dataset expansion re-records salient intervals with the experts: at 100 demos about two hours
# each for Transport and Tool Hang here (docs/datasets.md, "Dataset expansion");
# --config 'datasets={expansion: {held_out_share: 0.2}}' records a fifth of that.
tasks: [lift, can, square, tool_hang, transport]
results_dir: results/five_tasks
figures_dir: figures/five_tasks

policy:
  datasets: []
