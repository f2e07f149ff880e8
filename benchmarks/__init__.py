"""The pursuit-bench runner (the paper's experiments) and the speed benchmarks."""
