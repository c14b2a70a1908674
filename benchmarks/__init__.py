"""Speed and quality measurements; results go to docs/BENCHMARKS.md."""
