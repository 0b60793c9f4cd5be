"""Applications: the CLI and the commands it calls (run, calibrate, compare, sweep, bench)."""
