"""A lab's own labelled images (COCO keypoints): reading them, for evaluation and fine-tuning."""
