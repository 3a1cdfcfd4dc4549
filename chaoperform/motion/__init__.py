"""Motion model: skeletons of any topology, posture sequences, BVH and .poses.json, keyframe choice."""
