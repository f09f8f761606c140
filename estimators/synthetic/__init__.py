"""SYNTHETIC data, always labelled: simulated givers, tracker realism, grasp sample images, scheduling scenarios."""
