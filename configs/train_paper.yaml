# The paper's training (docs/paper.md, "Network"): ImageNet transfer learning with the soft-IoU loss,
# RMSprop lr 1e-3, batch 32, at most 10 epochs, early stopping on the validation split with patience 3.
# The paper trains the head only; set freeze_backbone_epochs below epochs to fine-tune the backbone afterwards.
model: paper
pretrained: imagenet
freeze_backbone_epochs: 10
epochs: 10
batch_size: 32
optimizer: rmsprop
lr: 0.001
scheduler: none
loss: iou
patience: 3
threshold: 0.9
augment: true
seed: 0
