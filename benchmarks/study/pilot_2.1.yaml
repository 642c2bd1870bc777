# The study-2.1 pilot (issue 37, item 3): does the fixed learner fit its own train building, and
# where does scratch's train return level off (the study's frames F are chosen there, at most
# 250k)? scratch on each task and blind (the RR_blind calibration) long enough to see the plateau,
# 2 pilot seeds (1001, 1002: not study seeds), train and test curves with 32 main-test-building
# episodes a point, the final score on every frozen val episode (never test). The learner is
# study-2.0's (bf16, lr 3e-4, the paper's other values), with the observation path fixed. The
# learning rate is constant, so one long run's curve shows every shorter budget.
#   OMP_NUM_THREADS=1 nohup midbench sweep benchmarks/study/pilot_2.1.yaml --out runs/pilot-2.1 --workers 2 \
#       --agents scratch --tasks MidNav,MidExplore > pilot-2.1.log 2>&1 &
#   python3 benchmarks/study/report.py benchmarks/study/pilot_2.1.yaml runs/pilot-2.1   # -> pilot_2.1.md
frames: 491520
tasks: [MidNav, MidExplore, MidPlan]
agents: [scratch, blind]
seeds: [1001, 1002]
run: {eval_every: 20480, eval_episodes: 32, checkpoint_every: 20480, final_split: val, protocol: pilot-2.1,
      precision: bf16, device: cpu}
ppo: {learning_rate: 3.0e-4}
