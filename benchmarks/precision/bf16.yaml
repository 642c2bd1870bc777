# The learning check of the precision issue, bf16 half: the proof configuration (MidPlan, scratch and
# feature:depth_zbuffer, 61,440 frames, final evaluation on every frozen val episode) with 5 seeds.
#   bash benchmarks/precision/run.sh      (both halves, one core each; resumable)
frames: 61440
tasks: [MidPlan]
agents: [scratch, "feature:depth_zbuffer"]
seeds: [0, 1, 2, 3, 4]
run: {eval_every: 10240, eval_episodes: 8, checkpoint_every: 10240, final_split: val, precision: bf16}
