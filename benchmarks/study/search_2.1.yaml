# The study-2.1 learner search (issue 37, item 3). The pilot (pilot_2.1.yaml, lr 3e-4, entropy 1e-4,
# value-loss weight 0.5) showed that scratch does not fit its train building: MidNav train return
# flat from 40,960 frames on, train success 0.46-0.66 over 163,840-327,680 frames (two seeds;
# random actions: 0.23), and MidPlan blind's test return around r_min to 225,280 frames, its train
# success falling from a peak of 0.36 to 0.145. Measured on each pilot run's last checkpoint
# (benchmarks/study/diagnose.py; PROTOCOL.md has the details):
# - Both policies had collapsed onto one action: MidNav scratch turns left on 73 % of its own train
#   observations (median entropy 0.32 of ln 3 = 1.10); MidPlan blind, probed with its target alone,
#   puts 0.00-0.05 on "left" at every bearing and turns right at 3 m and 6 m with the goal ahead.
# - MidNav scratch succeeds on every train episode that starts within 1 m of the crate, on 0.53 of
#   those at 1-2 m, 0.31 at 2-3 m, none beyond (80 episodes).
# - On the shared tower, the value term's gradient norm is 3-14x the policy term's (MidNav scratch)
#   and 16-480x (MidPlan blind; the first minibatch of 256 of each of 3 rollouts).
#   The paper's released configurations (alexsax/midlevel-reps, configs/gibson.py, all three tasks)
#   weight the value loss by 1e-3, not stable-baselines3's 0.5 that PPOConfig had (they also use
#   replay, which MidBench's PPO does not: "released" copies their coefficients only).
# So the points test the value weight first, then the entropy bonus, the update-to-data ratio (the
# issue's estimate of the paper's PPO is about 54k minibatch steps; 8 epochs of 256 over 245,760 frames make 7,680,
# minibatches of 64 make 30,720) and the control. The paper's way: the search is for scratch, its
# point then fixed for every agent; scored on every frozen val episode, never on test; 2 search
# seeds a point (2001, 2002: neither study nor pilot seeds). blind runs on MidPlan only, to see
# whether a point lifts the calibration agent above r_min. Each point's runs go to <out>/<point>/,
# with learner.csv (entropy, value loss, KL, clipping per update) beside the curves.
# Later the same day (PROTOCOL.md, "Yardsticks"), the first finding was superseded for MidNav. A
# seeker that sees the crate only while it is in its last 4 frames succeeds on 0.55-0.625 of the
# train episodes, and the control (seed 2001) gets 0.54 on them: within noise. MidPlan blind does
# not fit: 0.30-0.48 train success (0.24-0.43 on val), where a stack-memory detour gets 0.675 on
# train. So the points still to run went to MidPlan blind first, in the order ent1e-2, batch64,
# released, vf1e-3 (seed 2002), lr3e-4: a copy of this file with the points reordered, which the
# sweep accepts (a run's identity is its settings, not the file).
# Later still (2026-12-22, PROTOCOL.md, "Behaviour clones of the seeker, and the value loss's
# scale"): a behaviour clone of the seeker fits worse while the value loss of returns with an SD
# of 10 shares the tower (held-out accuracy 0.877, against 0.950 without it and 0.948 with the
# rewards scaled by 0.1), and at value weight 0.5 about half of PPO's updates end with the
# surrogate loss above 0. So the point lr3e-4_rs0.1 went first on MidPlan blind (a file with that
# point alone, as above): val -14.62 and -15.16, no better than the others.
# Later (2026-12-22, 15:04-): MidExplore scratch's first runs, seed 2001 at lr3e-4 and lr3e-4_rs0.1
# (val 2.43 and 3.27; uniform random actions 2.21 and 2.13, benchmarks/study/yardsticks_2.1/), then
# lr3e-4_rs0.1 on MidNav scratch (--points lr3e-4_rs0.1 --tasks MidNav --agents scratch).
#   OMP_NUM_THREADS=1 nohup midbench sweep benchmarks/study/search_2.1.yaml --out runs/search-2.1 --workers 2 \
#       --tasks MidNav --agents scratch > search-2.1.log 2>&1 &
#   OMP_NUM_THREADS=1 nohup midbench sweep benchmarks/study/search_2.1.yaml --out runs/search-2.1 --workers 2 \
#       --tasks MidPlan --agents blind > search-2.1-MidPlan.log 2>&1 &
#   python3 benchmarks/study/report.py benchmarks/study/search_2.1.yaml runs/search-2.1   # -> search_2.1.md
frames: 245760
tasks: [MidNav, MidExplore, MidPlan]
agents: [scratch, blind]   # blind on MidPlan only: does the point lift the calibration agent above r_min?
seeds: [2001, 2002]
run: {eval_every: 20480, eval_episodes: 32, checkpoint_every: 20480, final_split: val, protocol: search-2.1,
      precision: bf16, device: cpu}
search:
  lr3e-4_vf1e-3: {learning_rate: 3.0e-4, vf_coef: 0.001}   # the paper's released value-loss weight (midlevel-reps)
  lr3e-4_ent1e-2: {learning_rate: 3.0e-4, ent_coef: 0.01}
  released: {vf_coef: 0.001}                             # midlevel-reps' Gibson configs: lr 1e-4, entropy 1e-4, value 1e-3
  lr3e-4_ent1e-2_batch64: {learning_rate: 3.0e-4, ent_coef: 0.01, batch_size: 64}   # 4x the minibatch steps
  lr3e-4: {learning_rate: 3.0e-4}                        # the pilot's (study-2.0's) setting: the control
  lr3e-4_rs0.1: {learning_rate: 3.0e-4, reward_scale: 0.1}   # returns of SD about 1 (PROTOCOL.md, "Behaviour clones of the seeker")
