"""Training: soft-IoU transfer learning with early stopping, checkpoints, resume and DDP."""
