# The paper's zoo at CPU scale: every control group, every single feature, max-coverage and random
# sets for k = 1..4, three seeds, on the three tasks. 3 x 33 x 3 = 297 runs; at the throughput of
# `midbench bench-train` this is days of one CPU core, so run it on a cluster:
#   midbench sweep baselines/zoo.yaml --backend ray --address auto --out runs/zoo
frames: 1000000
tasks: [MidNav, MidExplore, MidPlan]
agents: [scratch, blind, random_projection, pixels, random_actions,
         "feature:autoencoding", "feature:class_object", "feature:class_scene", "feature:curvature",
         "feature:denoising", "feature:depth_euclidean", "feature:depth_zbuffer", "feature:edge_occlusion",
         "feature:edge_texture", "feature:inpainting", "feature:jigsaw", "feature:keypoints2d",
         "feature:keypoints3d", "feature:normal", "feature:reshading", "feature:room_layout",
         "feature:segment_semantic", "feature:segment_unsup25d", "feature:segment_unsup2d",
         "feature:vanishing_point",
         "max_coverage:k1", "max_coverage:k2", "max_coverage:k3", "max_coverage:k4",
         "random_set:k2:s0", "random_set:k3:s0", "random_set:k4:s0", "random_set:k2:s1"]
seeds: [0, 1, 2]
