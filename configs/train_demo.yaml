# `make demo`: the paper's network trained from scratch (no downloads) on ~120 synthetic frames of one site,
# within 10 minutes on 2 CPU cores, tested on the other site. Tuned in the README's accuracy run.
model: paper
pretrained: none
freeze_backbone_epochs: 0
epochs: 60
batch_size: 8
optimizer: adam
lr: 0.002
scheduler: cosine
loss: bce_iou
patience: 8
threshold: 0.9
augment: true
seed: 0
max_minutes: 9.0
