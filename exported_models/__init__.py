"""The shipped models (ONNX + manifest), installed as package data; ``neuroctl models`` lists them."""
