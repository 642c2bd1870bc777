# The reference study (issue 12; protocol study-2.0, PROTOCOL.md): every zoo agent on the three
# tasks of benchmark 2.0, 61,440 frames a run, three seeds (five for scratch and blind; each task's
# top three features get seeds 3 and 4 after round one, chosen on val), every seed scored on the
# complete test split and on val. PPO: the search's choice per task (search.md, search_MidPlan_2.md).
# Withdrawn (issue 37; PROTOCOL.md, "Withdrawn: study-2.0"): study-2.0 ran this file with the
# observation-path bug (black images at evaluation and in PPO's value bootstrap); its runs, results,
# policies and reports were removed. The choices in it rest on those runs: MidPlan's PPO point (from
# study-2.0's search) and each task's top three features' seeds 3 and 4 (chosen on its val results).
#   OMP_NUM_THREADS=1 nohup midbench sweep benchmarks/study/study.yaml --out runs/study --workers 2 > study.log 2>&1 &
#   python3 benchmarks/study/budget.py                    # what it costs, projected from the pilot
# Feature agents use the shipped bank (the 2.0 bank trained at 6,000 steps): their configs record
# each feature's weights by SHA-256, and a run is refused if the bank changed under it.
frames: 61440
tasks:
  MidNav:
    extra_seeds: {scratch: [3, 4], blind: [3, 4], "feature:edge_texture": [3, 4], "feature:curvature": [3, 4], "feature:inpainting": [3, 4]}
  MidExplore:
    extra_seeds: {scratch: [3, 4], blind: [3, 4], "feature:depth_euclidean": [3, 4], "feature:reshading": [3, 4], "feature:depth_zbuffer": [3, 4]}
  MidPlan:
    ppo: {learning_rate: 1.0e-3, n_steps: 256, n_epochs: 4}
    extra_seeds: {scratch: [3, 4], blind: [3, 4], "feature:depth_euclidean": [3, 4], "feature:depth_zbuffer": [3, 4], "feature:normal": [3, 4]}
agents: [scratch, blind, random_projection, pixels, random_actions,
         "feature:autoencoding", "feature:class_object", "feature:class_scene", "feature:curvature",
         "feature:denoising", "feature:depth_euclidean", "feature:depth_zbuffer", "feature:edge_occlusion",
         "feature:edge_texture", "feature:inpainting", "feature:jigsaw", "feature:keypoints2d",
         "feature:keypoints3d", "feature:normal", "feature:reshading", "feature:room_layout",
         "feature:segment_semantic", "feature:segment_unsup25d", "feature:segment_unsup2d",
         "feature:vanishing_point",
         "max_coverage:k2", "max_coverage:k3", "max_coverage:k4",
         "random_set:k2", "random_set:k3", "random_set:k4"]
seeds: [0, 1, 2]
run: {eval_every: 6144, eval_episodes: 8, checkpoint_every: 6144, final_split: both, protocol: study-2.0,
      precision: bf16, device: cpu}    # one learner for every run: bf16 on the CPU's matrix units (PROTOCOL.md)
ppo: {learning_rate: 3.0e-4}
