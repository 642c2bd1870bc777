# study-2.0's (withdrawn, issue 37: PROTOCOL.md, "Withdrawn: study-2.0"): its runs and reports were
# removed; the file is kept as the configuration it ran.
# The study's pilot on MidPlan (issue 12): at the study's budget (61,440 frames) and the PPO point
# MidPlan's second search round chose (search_MidPlan_2_choice.json: lr 1e-3, 256 steps x 4
# epochs), does a feature agent separate from scratch? Blind is left out: at every point of the
# second round it stayed below r_min = -20 on val up to 163,840 frames (PROTOCOL.md). One pilot
# seed (1001: not a study seed).
#   OMP_NUM_THREADS=1 midbench sweep benchmarks/study/pilot_MidPlan.yaml --out runs/pilot
#   python3 benchmarks/study/report.py benchmarks/study/pilot_MidPlan.yaml runs/pilot   # -> pilot_MidPlan.md
frames: 61440
tasks: [MidPlan]
agents: [scratch, "feature:depth_euclidean"]
seeds: [1001]
run: {eval_every: 6144, eval_episodes: 8, checkpoint_every: 6144, final_split: val, protocol: pilot-2.0}
ppo: {learning_rate: 1.0e-3, n_steps: 256, n_epochs: 4}
