"""The headless estimator engine: recordings, frames, intent, static / dynamic / integrated OTP."""
