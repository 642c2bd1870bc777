"""Mid-level features: the names of the bank, affinities between features, max-coverage selection.

The 20 feature names follow visualpriors (the package of the paper's released encoders).
"""

FEATURES = (
    "autoencoding", "class_object", "class_scene", "curvature", "denoising", "depth_euclidean",
    "depth_zbuffer", "edge_occlusion", "edge_texture", "inpainting", "jigsaw", "keypoints2d",
    "keypoints3d", "normal", "reshading", "room_layout", "segment_semantic", "segment_unsup25d",
    "segment_unsup2d", "vanishing_point",
)

# The feature sets the visualpriors package hard-codes as its max-coverage sets (its solver code
# does not run in any release), for comparison with what our selector picks.
VISUALPRIORS_MAX_COVERAGE = {
    1: ("autoencoding",),
    2: ("segment_unsup2d", "segment_unsup25d"),
    3: ("edge_texture", "reshading", "curvature"),
    4: ("normal", "keypoints2d", "segment_unsup2d", "segment_semantic"),
}


def check_feature(name: str) -> str:
    if name not in FEATURES:
        raise ValueError(f"feature {name!r} is not in the bank; allowed: {', '.join(FEATURES)}")
    return name
