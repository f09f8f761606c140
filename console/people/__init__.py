"""Several people at once: live collaboration estimates and the one-to-many queue."""
