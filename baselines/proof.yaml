# The learning proof of the zoo issue: on this 2-core machine, with the frame budget below, do
# feature agents beat blind on MidPlan and MidExplore, and does scratch show a train/test gap?
#   midbench sweep baselines/proof.yaml --out runs/proof
# Curves: runs/proof/<task>/<agent>/seed0/curves.csv (train buildings vs the main test building);
# the final evaluation: every frozen val episode (results_val.json, the leaderboard's reference
# val entries; the full test split is hours of CPU for MidExplore).
frames: 61440
tasks: [MidPlan, MidExplore]
agents: [blind, scratch, "feature:depth_zbuffer"]
seeds: [0]
run: {eval_every: 10240, eval_episodes: 8, checkpoint_every: 10240, final_split: val}
