"""The experiment harness: CLI, YAML experiments, run directories, TensorBoard, summaries."""
