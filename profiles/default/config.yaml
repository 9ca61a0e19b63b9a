# Snakemake workflow profile read by every local run from the project root (`snakemake -j2`,
# `make study`); the SLURM profiles (--workflow-profile profiles/slurm) replace it and keep
# Snakemake's default submission limit.
#
# Snakemake's job rate limiter (default 100 jobs per 1 s) makes every pass of its scheduler
# loop start a timer that wakes the loop again after that timespan, and each wake-up starts
# another: every finished job adds one more such chain, and while ready jobs wait for a free
# core each chain wakes the loop once per timespan. Under the default 1 s the default study's
# scheduler used a quarter of a core once 160 jobs had finished (docs/workflow.md,
# Performance). 100 jobs per 10 s is still no limit for local jobs (each takes over a second)
# and wakes the loop ten times less often. The price: the timers keep Snakemake's process
# alive for up to 10 s after a run ends.
max-jobs-per-timespan: "100/10s"
