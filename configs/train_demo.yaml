# `make demo`: the paper's network trained from scratch (no downloads) on ~120 synthetic frames of one site,
# within 10 minutes on 2 CPU cores, tested on the other site. Measured (synth --frames 40 --seed 1, grugliasco
# trains, baone tests, true masks): 40 epochs in 4.1 min at 18 img/s on a busy 2-core machine; test IoU 0.899 and
# pixel accuracy 96.5% at threshold 0.9. Differences from the paper's config, and why: no pretrained weights
# (offline); Adam + cosine over more epochs, since from scratch the network needs many more steps than a
# fine-tune; small batches for more steps per epoch; faster BatchNorm statistics (bn_momentum).
model: paper
pretrained: none
freeze_backbone_epochs: 0
epochs: 40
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
threads: 0  # the cores free when training starts: 24.6 img/s with 2 threads on a quiet 2-core machine against 17.8 with 1; with one core taken 2 threads fall to 8.1, so it takes 1
