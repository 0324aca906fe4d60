"""The experiment layer: run specs, curriculum training, sweeps, results, figures, the demo and the CLI."""
