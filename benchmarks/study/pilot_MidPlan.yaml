# The study's pilot on MidPlan (issue 12), second try: the PPO point round two of the search chose
# (search_MidPlan_2_choice.json: lr 1e-3, 256 steps x 4 epochs), three times round two's frames:
# do blind and scratch rise above r_min = -20 on val (round two: blind -22.8 to -28.0, scratch
# -19.3 to -21.1 at 163,840 frames), and does a feature agent separate from scratch? One pilot seed
# (1001: not a study seed). The learning rate is constant, so the curve shows every shorter budget.
#   OMP_NUM_THREADS=1 midbench sweep benchmarks/study/pilot_MidPlan.yaml --out runs/pilot
#   python3 benchmarks/study/report.py benchmarks/study/pilot_MidPlan.yaml runs/pilot   # -> pilot_MidPlan.md
frames: 491520
tasks: [MidPlan]
agents: [blind, scratch, "feature:depth_euclidean"]
seeds: [1001]
run: {eval_every: 49152, eval_episodes: 8, checkpoint_every: 49152, final_split: val, protocol: pilot-2.0}
ppo: {learning_rate: 1.0e-3, n_steps: 256, n_epochs: 4}
