# The reference study, study-2.1 (issue 37; PROTOCOL.md, "study-2.1"): every zoo agent on the three
# tasks of benchmark 2.1, five seeds (0-4; the max-coverage and random sets none yet, at most three:
# the issue's first cut for the budget), every seed scored on the complete test split and on val,
# test curves of 32 main-test-building episodes at 7 points (every F / 6 frames, frame 0 included).
# After the five-seed round the top three single features of MidNav and MidExplore, chosen on val, get seeds 5-9
# (top_three.py adds them to the extra_seeds lines below: H3's contrasts need 10 seeds, as in the
# paper). The runs go seed by seed, each seed's in an order drawn from `shuffle` (every agent gets the
# same mix of the machines the study lands on; each run records its kind).
#   nohup bash benchmarks/study/run.sh > study.log 2>&1 &      # resumable, both cores, commits as runs land
#   python3 benchmarks/study/budget.py                         # what it costs, projected
# It replaces study-2.0 (withdrawn: PROTOCOL.md, "Withdrawn: study-2.0"). Feature agents use the
# shipped bank: their configs record each feature's weights by SHA-256, and a run is refused if the
# bank changed under it.
frames: 61440
shuffle: 21
tasks:
  MidNav:
    extra_seeds: {}
  MidExplore:
    extra_seeds: {}
  MidPlan:
agents: [scratch, blind, random_projection, pixels, random_actions,
         "feature:autoencoding", "feature:class_object", "feature:class_scene", "feature:curvature",
         "feature:denoising", "feature:depth_euclidean", "feature:depth_zbuffer", "feature:edge_occlusion",
         "feature:edge_texture", "feature:inpainting", "feature:jigsaw", "feature:keypoints2d",
         "feature:keypoints3d", "feature:normal", "feature:reshading", "feature:room_layout",
         "feature:segment_semantic", "feature:segment_unsup25d", "feature:segment_unsup2d",
         "feature:vanishing_point",
         "max_coverage:k2", "max_coverage:k3", "max_coverage:k4",
         "random_set:k2", "random_set:k3", "random_set:k4"]
seeds: [0, 1, 2, 3, 4]
# The sets have no seeds yet (the issue's first cut: PROTOCOL.md, "Rule for the budget"): seeds 0-2
# go here once the study's own runs project them within the budget.
agent_seeds: {"max_coverage:k2": [], "max_coverage:k3": [], "max_coverage:k4": [],
              "random_set:k2": [], "random_set:k3": [], "random_set:k4": []}
run: {eval_every: 10240, eval_episodes: 32, checkpoint_every: 10240, final_split: both, protocol: study-2.1,
      precision: bf16, device: cpu}    # one learner for every run: bf16 products (PROTOCOL.md)
# PPO: the control, chosen by search_2.1_at_F.yaml's registered rule (PROTOCOL.md, "The PPO point, chosen"):
# rewards x 0.1 was below it on MidExplore's val at 61,440 frames by more than one SE of the difference.
ppo: {learning_rate: 3.0e-4}
