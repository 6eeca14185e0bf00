# `make demo`: the paper's network trained from scratch (no downloads) on the synthetic frames of four sites (the
# named training site and three random companions, 120 frames each), within a 10-minute budget on 2 CPU cores,
# tested on an unseen site. Differences from the paper's config, and why: one more 1x1 classifier at 1/4 resolution
# (paper-fine: the paper's x8 mask cannot draw leaf gaps finer than 8 pixels, which caps pixel accuracy on open
# canopy, scripts/mask_resolution.py); no pretrained weights (offline); Adam + cosine over more epochs, since from
# scratch the network needs many more steps than a fine-tune; small batches for more steps per epoch; faster
# BatchNorm statistics (bn_momentum); wide colour and geometry augmentation, so that what is learnt holds on a
# vineyard of other colours. Measured figures per pair of sites: docs/experiments.md.
model: paper-fine
pretrained: none
freeze_backbone_epochs: 0
epochs: 20  # 432 training frames an epoch: twice the steps of 40 epochs over one site
batch_size: 8
optimizer: adam
lr: 0.002
scheduler: cosine
loss: iou
patience: 8
threshold: 0.9
bn_momentum: 0.1
augment: true
seed: 0
max_minutes: 9.0
# the cores free before each epoch, decided again every epoch (a busy core can make 2 threads slower than 1:
# docs/experiments.md#training-threads)
threads: 0
