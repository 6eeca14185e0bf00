"""ONNX export, the one place for formats: the graph, precision passes (FP16, INT8), parity, metadata."""
