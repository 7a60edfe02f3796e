"""A run's results folder: files, metrics, saturation and command quality."""
