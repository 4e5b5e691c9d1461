"""plpipe benchmark suite (issue 7): ``python -m benchmarks`` or ``make bench``.

plpipe per stage and end to end against a baseline written without plpipe
(:mod:`benchmarks.baseline`), on simulated experiments of the paper's
set-up from 10 thousand to 10 million samples, in CSV and Parquet, and a
batch of experiments; results in benchmarks/results/.
"""
