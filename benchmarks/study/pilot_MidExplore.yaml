# study-2.0's (withdrawn, issue 37: PROTOCOL.md, "Withdrawn: study-2.0"): its runs and reports were
# removed; the file is kept as the configuration it ran.
# The study's pilot on MidExplore (issue 12): how many frames F before blind and scratch have clearly left
# their starting level on the train building, and a feature agent (the paper's best for this task)
# separates from scratch. PPO: the search's choice (search_choice.json). One pilot seed (1001: not a study
# seed). The learning rate is constant, so one long run's curve shows every shorter budget.
#   OMP_NUM_THREADS=1 midbench sweep benchmarks/study/pilot_MidExplore.yaml --out runs/pilot
#   python3 benchmarks/study/report.py benchmarks/study/pilot_MidExplore.yaml runs/pilot   # -> pilot_MidExplore.md
frames: 122880
tasks: [MidExplore]
agents: [blind, scratch, "feature:depth_euclidean"]
seeds: [1001]
run: {eval_every: 12288, eval_episodes: 8, checkpoint_every: 12288, final_split: val, protocol: pilot-2.0}
ppo: {learning_rate: 3.0e-4}
