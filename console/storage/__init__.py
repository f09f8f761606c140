"""The operator's files: model store, user folders, recordings written in the console, background training."""
