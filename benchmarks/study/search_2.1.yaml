# The study-2.1 learner search (issue 37, item 3), to run if the pilot (pilot_2.1.yaml) shows that
# scratch does not fit its train building. Its first 200k frames on MidNav did not: the train
# success levelled off at about 0.55-0.65 from 40k frames on (two seeds). The paper's way:
# a search for scratch, then the setting fixed for every agent; scored on every frozen val episode,
# never on test; 2 search seeds a point (2001, 2002: neither study nor pilot seeds). Each point's
# runs go to <out>/<point>/.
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
  paper: {}                                              # lr 1e-4, entropy 1e-4, 8 epochs (paper)
  lr3e-4: {learning_rate: 3.0e-4}                        # the pilot's (study-2.0's) setting
  lr3e-4_ent1e-2: {learning_rate: 3.0e-4, ent_coef: 0.01}
  lr1e-4_ent1e-2: {learning_rate: 1.0e-4, ent_coef: 0.01}
  lr3e-4_ent1e-2_vf0.25: {learning_rate: 3.0e-4, ent_coef: 0.01, vf_coef: 0.25}   # the shared trunk: less of the value loss
