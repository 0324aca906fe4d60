"""The library's and the env's benchmarks: ``python -m benchmarks.<name>`` from the repository root."""
