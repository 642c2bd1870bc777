# study-2.0's (withdrawn, issue 37: PROTOCOL.md, "Withdrawn: study-2.0"): its runs and reports were
# removed; the file is kept as the configuration it ran.
# The reference study's hyperparameter search (issue 12), the paper's way: "for each task ... a
# hyperparameter search optimized for the scratch baseline; we then fix this setting and reuse it
# for every feature". Scratch only, one search seed (1000: not a study seed), short runs, scored on
# every frozen val episode, never on test. Each point's runs go to <out>/<point>/.
#   OMP_NUM_THREADS=1 midbench sweep benchmarks/study/search.yaml --out runs/search --workers 2
#   python3 benchmarks/study/report.py benchmarks/study/search.yaml runs/search   # -> search.md
frames: 81920
tasks: [MidNav, MidExplore, MidPlan]
agents: [scratch]
seeds: [1000]
run: {eval_every: 16384, eval_episodes: 8, checkpoint_every: 16384, final_split: val, protocol: search-2.0}
search:
  paper: {}                                           # lr 1e-4, entropy 1e-4, 8 epochs, 128 steps (paper)
  lr3e-4: {learning_rate: 3.0e-4}
  lr3e-4_ent1e-2: {learning_rate: 3.0e-4, ent_coef: 0.01}
  lr1e-3_ent1e-2: {learning_rate: 1.0e-3, ent_coef: 0.01}
  lr3e-4_ent1e-2_long: {learning_rate: 3.0e-4, ent_coef: 0.01, n_steps: 256, n_epochs: 4}
