"""Exported models behind ONNX Runtime (numpy + OpenCV + onnxruntime only)."""
