"""Shipped defaults: demonstrations, default model folder, sensor pose, config."""
