"""plpipe benchmark suite (issues 7, 13 and 16): ``python -m benchmarks`` or ``make bench``.

plpipe per stage and end to end against a baseline written without plpipe
(:mod:`benchmarks.baseline`), on simulated experiments of the paper's
set-up from 10 thousand to 10 million samples (100 million opt-in, Parquet),
in CSV and Parquet, and a batch of experiments; the start-up of the command,
the bias stage as a user reruns it, Table III against whole columns on long
logs, and the floor of the machine (:mod:`benchmarks.floor`); results in
benchmarks/results/.
"""
