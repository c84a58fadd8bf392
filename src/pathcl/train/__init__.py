"""Training loops, one module per environment (``pathcl.train.maze``), checkpoints and run directories."""
