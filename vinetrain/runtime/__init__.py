"""Running a trained model: one inference interface, ONNX Runtime sessions, latency."""
