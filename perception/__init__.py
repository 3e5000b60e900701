"""Pose estimation from RGB-D images with known CAD models (see the perception issue)."""
