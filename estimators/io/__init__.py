"""Files on disk: recordings (CSV + JSON sidecar), model folders (JSON + NPZ + CSV), atomic writes."""
