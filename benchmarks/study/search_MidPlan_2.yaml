# study-2.0's (withdrawn, issue 37: PROTOCOL.md, "Withdrawn: study-2.0"): its runs and reports were
# removed; the file is kept as the configuration it ran.
# The second round of the MidPlan search (issue 12). Round one (search.yaml, 81,920 frames) left
# every point at the floor on val, and the pilot then found blind with the paper's values still at
# r_min after 327,680 frames (pilot.md). So: the points that moved the train return in round one
# (256 steps x 4 epochs) and a larger learning rate, twice as many frames, scratch as the paper's
# rule says, and blind beside it (the pilot's criterion: blind must leave r_min). Seed 1000, val.
#   OMP_NUM_THREADS=1 midbench sweep benchmarks/study/search_MidPlan_2.yaml --out runs/search2
#   python3 benchmarks/study/report.py benchmarks/study/search_MidPlan_2.yaml runs/search2
frames: 163840
tasks: [MidPlan]
agents: [blind, scratch]
seeds: [1000]
run: {eval_every: 16384, eval_episodes: 8, checkpoint_every: 16384, final_split: val, protocol: search-2.0}
search:
  lr3e-4_ent1e-2_long: {learning_rate: 3.0e-4, ent_coef: 0.01, n_steps: 256, n_epochs: 4}
  lr1e-3_ent1e-2_long: {learning_rate: 1.0e-3, ent_coef: 0.01, n_steps: 256, n_epochs: 4}
  lr1e-3_long: {learning_rate: 1.0e-3, n_steps: 256, n_epochs: 4}
