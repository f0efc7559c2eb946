"""Top-down keypoint refiner: precise keypoints and class from a scale-normalised crop per box."""
