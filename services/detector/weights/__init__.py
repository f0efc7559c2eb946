"""The shipped detector weights (data only; a package so that package-data ships the .pt file)."""
