"""The operator console (viser app), live sources and the `handover` command."""
