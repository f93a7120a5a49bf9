"""Inference: test-time augmentation and a predictor producing masks, contours and points."""
