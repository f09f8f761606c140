"""From recordings to models: reach segments, training demonstrations, `train_model`."""
