# study-2.0's (withdrawn, issue 37: PROTOCOL.md, "Withdrawn: study-2.0"): its runs and reports were
# removed; the file is kept as the configuration it ran.
# The study's first pilot on MidPlan (issue 12), with the PPO values round one of the search picked
# (the paper's; no point had left the floor, so the pick was the rule's, not evidence): does blind
# leave r_min = -20 on the train building, and by how many frames? It did not by 327,680 frames
# (pilot_MidPlan_paper.md), so scratch and the feature agent were not run with these values and the
# MidPlan search got a second round (search_MidPlan_2.yaml). One pilot seed (1001: not a study seed).
#   OMP_NUM_THREADS=1 midbench sweep benchmarks/study/pilot_MidPlan_paper.yaml --out runs/pilot_paper
#   python3 benchmarks/study/report.py benchmarks/study/pilot_MidPlan_paper.yaml runs/pilot_paper
frames: 327680
tasks: [MidPlan]
agents: [blind]
seeds: [1001]
run: {eval_every: 32768, eval_episodes: 8, checkpoint_every: 32768, final_split: val, protocol: pilot-2.0}
ppo: {}
