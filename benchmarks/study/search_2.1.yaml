# The study-2.1 learner search (issue 37, item 3). The pilot (pilot_2.1.yaml, lr 3e-4, entropy 1e-4)
# showed that scratch does not fit its train building: MidNav train success levelled off at about
# 0.55-0.65 from 40k frames on (two seeds, 327,680 frames), and MidPlan blind swung around r_min
# to 225,280 frames. Both policies had collapsed onto one action: MidNav scratch turns left on 73 %
# of its own train observations (median entropy 0.32 of ln 3 = 1.10), and MidPlan blind, probed
# with its target alone, puts probability 0.00-0.05 on "left" at every bearing and turns right at
# 3 m and 6 m even when the goal is straight ahead. So the points test the entropy bonus first,
# then the learning rate, the value loss's share of the shared trunk, and the update-to-data ratio
# (the paper's PPO made about 54k minibatch steps; 8 epochs of 256 over 245,760 frames make 7,680,
# minibatches of 64 make 30,720). The paper's way: the search is for scratch, its point then fixed
# for every agent; scored on every frozen val episode, never on test; 2 search seeds a point (2001,
# 2002: neither study nor pilot seeds). Runs go point by point, in this order; each point's runs
# go to <out>/<point>/, with learner.csv (entropy, value loss, KL, clipping per update) beside the curves.
#   OMP_NUM_THREADS=1 nohup midbench sweep benchmarks/study/search_2.1.yaml --out runs/search-2.1 --workers 2 \
#       --tasks MidNav > search-2.1.log 2>&1 &
#   python3 benchmarks/study/report.py benchmarks/study/search_2.1.yaml runs/search-2.1   # -> search_2.1.md
frames: 245760
tasks: [MidNav, MidExplore, MidPlan]
agents: [scratch]
seeds: [2001, 2002]
run: {eval_every: 20480, eval_episodes: 32, checkpoint_every: 20480, final_split: val, protocol: search-2.1,
      precision: bf16, device: cpu}
search:
  lr3e-4_ent1e-2: {learning_rate: 3.0e-4, ent_coef: 0.01}
  lr3e-4: {learning_rate: 3.0e-4}                        # the pilot's (study-2.0's) setting: the control
  lr3e-4_ent1e-2_batch64: {learning_rate: 3.0e-4, ent_coef: 0.01, batch_size: 64}   # 4x the minibatch steps
  lr1e-4_ent1e-2: {learning_rate: 1.0e-4, ent_coef: 0.01}
  lr3e-4_ent1e-2_vf0.25: {learning_rate: 3.0e-4, ent_coef: 0.01, vf_coef: 0.25}   # the shared trunk: less of the value loss
  paper: {}                                              # lr 1e-4, entropy 1e-4, 8 epochs (paper)
