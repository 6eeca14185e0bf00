"""`vinetrain prune`: a smaller network from a trained checkpoint, optionally fine-tuned, as a vinetrain checkpoint.

structured    channel pruning with torch-pruning's dependency graph. The channels whose BatchNorm scale is
              smallest go (they contribute least to the next layer: "network slimming"), the same share `ratio`
              of every prunable layer, rounded down to multiples of `round_to` and never below one block of
              it (a ratio that only fewer channels could reach is refused; the report says the share removed,
              which rounding makes differ from `ratio`: 0.33 at 0.3, 0.89 at 0.9 on the paper's network). The
              graph ties together what must shrink together: depthwise convs and their expansions, the
              squeeze-excitation convs, the head taps (each tapped expansion feeds both the backbone and a head
              classifier). The 1-channel classifiers are kept, so the output stays N x 1 x H x W. The result is
              fewer MACs and a faster dense runtime. Measured on the demo (ratio 0.3, 3 fine-tuning epochs,
              channels in multiples of 8): test IoU 0.860 with BatchNorm scales, 0.854 with group L2 and 0.845
              with L1 magnitudes, from 0.872.
unstructured  L1-magnitude pruning of the share `ratio` of all conv weights (torch.nn.utils.prune, global), made
              permanent. The shape is unchanged: a dense runtime (ONNX Runtime, TensorRT, TFLite) gets no faster
              from zeros; only a sparse kernel or a compressing file format would gain.

The output checkpoint holds a channel spec and a state dict (read with weights_only=True, no pickled modules), so
every command that takes a checkpoint takes it. Fine-tuning (`finetune_epochs` on `data`) runs the training loop
from the pruned weights with the source run's config and learning rate (or `finetune_lr`; a tenth of the
source's recovered less: 0.834 against 0.845 test IoU on the demo); its run folder is kept beside the output.
A report of parameters, MACs, file size, sparsity, validation IoU and ONNX Runtime latency, before and after, is
printed and written as OUT.report.json.
"""
