# The paper's own B2 (TSD-condensed) and B3 (full) datasets of simulated Robomimic tasks: frames and
# success rate (%), as reported by Zhao et al. (2026). The
# paper's other tasks are averaged there ("25% less data on average"), not reported per dataset.
can: {B2: {frames: 13321, success: 92.0}, B3: {frames: 23207, success: 93.7}}
transport: {B2: {frames: 79044, success: 95.3}, B3: {frames: 93752, success: 89.3}}
