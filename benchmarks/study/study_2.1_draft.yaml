# A draft of study-2.1's zoo, for pricing only (PROTOCOL.md, "Compute for study-2.1, first
# projection"): study.yaml's agents, seeds 0-4, seeds 5-9 for MidNav's and MidExplore's top three
# features (study-2.0's picks as placeholders: study-2.1 chooses them on its own val results), 12
# test-curve points of 32 episodes. F (frames) and the PPO point are not chosen yet; not to be run.
#   python3 benchmarks/study/budget.py benchmarks/study/study_2.1_draft.yaml --measured benchmarks/study/search_2.1/*/*/*/seed*
# (the projection's other rows: frames 61440 or 245760, with eval_every and checkpoint_every F / 12)
agents:
- scratch
- blind
- random_projection
- pixels
- random_actions
- feature:autoencoding
- feature:class_object
- feature:class_scene
- feature:curvature
- feature:denoising
- feature:depth_euclidean
- feature:depth_zbuffer
- feature:edge_occlusion
- feature:edge_texture
- feature:inpainting
- feature:jigsaw
- feature:keypoints2d
- feature:keypoints3d
- feature:normal
- feature:reshading
- feature:room_layout
- feature:segment_semantic
- feature:segment_unsup25d
- feature:segment_unsup2d
- feature:vanishing_point
- max_coverage:k2
- max_coverage:k3
- max_coverage:k4
- random_set:k2
- random_set:k3
- random_set:k4
frames: 122880
ppo:
  learning_rate: 0.0003
run:
  checkpoint_every: 10240
  device: cpu
  eval_episodes: 32
  eval_every: 10240
  final_split: both
  precision: bf16
  protocol: study-2.1-draft
seeds:
- 0
- 1
- 2
- 3
- 4
tasks:
  MidExplore:
    extra_seeds:
      feature:depth_euclidean:
      - 5
      - 6
      - 7
      - 8
      - 9
      feature:depth_zbuffer:
      - 5
      - 6
      - 7
      - 8
      - 9
      feature:reshading:
      - 5
      - 6
      - 7
      - 8
      - 9
  MidNav:
    extra_seeds:
      feature:curvature:
      - 5
      - 6
      - 7
      - 8
      - 9
      feature:edge_texture:
      - 5
      - 6
      - 7
      - 8
      - 9
      feature:inpainting:
      - 5
      - 6
      - 7
      - 8
      - 9
  MidPlan: {}
