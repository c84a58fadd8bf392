"""Training: the trainer modules, one per environment (``pathcl.train.maze``), the one generic ``train`` /
``load_policy`` / ``benchmark`` built on the shared loop (``pathcl.train.generic``, ``pathcl.train.loop``), checkpoints
and run directories."""
