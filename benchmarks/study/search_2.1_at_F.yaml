# The search's two last points scored on val at the study's F (issue 37; PROTOCOL.md, "The PPO point
# at the study's F"). search_2.1.yaml scored its points at 245,760 frames, where rewards x 0.1 led on
# MidExplore's val (two-seed means 2.94 against the control's 2.42); study.yaml stops at 61,440,
# where both of its seeds' train returns were below the control's (2.86 and 1.93 against 5.49 and
# 4.57). So the two points run again to 61,440 frames, scored there on val, with the study's curve
# points; the study takes the point this file's rule (PROTOCOL.md) picks.
#   OMP_NUM_THREADS=1 nohup midbench sweep benchmarks/study/search_2.1_at_F.yaml --out runs/search-2.1-at-F \
#       --workers 2 > search-at-F.log 2>&1 &
#   python3 benchmarks/study/report.py benchmarks/study/search_2.1_at_F.yaml benchmarks/study/search_2.1_at_F
frames: 61440
tasks: [MidExplore, MidNav]
agents: [scratch]
seeds: [2001, 2002]
shuffle: 21
run: {eval_every: 10240, eval_episodes: 32, checkpoint_every: 10240, final_split: val, protocol: search-2.1,
      precision: bf16, device: cpu}
# The rule registered in PROTOCOL.md before any val result at 61,440 (report.py's non_inferior):
rule: {control: lr3e-4, candidate: lr3e-4_rs0.1}
search:
  lr3e-4: {learning_rate: 3.0e-4}                            # the control
  lr3e-4_rs0.1: {learning_rate: 3.0e-4, reward_scale: 0.1}   # the candidate
