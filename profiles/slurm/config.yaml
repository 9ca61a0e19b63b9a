# Snakemake workflow profile for SLURM (snakemake-executor-plugin-slurm >= 2.8, Snakemake 9).
#
#   snakemake --workflow-profile profiles/slurm                     # default study
#   snakemake --workflow-profile profiles/slurm --configfile config/quick.yaml
#
# This profile assumes NO accounting database (job status from squeue; needs MinJobAge >= 600 s
# in slurm.conf, check with `scontrol show config | grep MinJobAge`).  For a cluster with
# slurmdbd use profiles/slurm-sacct instead.
#
# Partition / account without editing this file (read when Snakemake starts):
#   OBSSTUDY_SLURM_PARTITION=compute   -> slurm_partition for every job (default: the cluster's default partition)
#   OBSSTUDY_SLURM_ACCOUNT=myproject   -> slurm_account for every job (default: none)
#   OBSSTUDY_SLURM_GROUP_SIZE=4        -> models per simulation batch (cluster job), default 4
# Command-line options always win over this file (e.g. --jobs 200, --group-components sim=20).
__use_yte__: true
__definitions__:
  - import os

executor: slurm
# at most this many SLURM jobs queued or running at once
jobs: 50
# cores: 1 on purpose.  Plugin 2.8.0 runs the jobs of a batch (job group) one after another
# inside the cluster job (it starts the inner Snakemake with --jobs 1; upstream issue
# snakemake-executor-plugin-slurm#469).  Snakemake sizes a batch by packing its jobs into
# layers that fit into --cores; with --cores 1 the request matches what really happens:
# 1 CPU, the largest memory of its jobs, the sum of their runtimes.  (A batch sized for more
# cores than one node has would stay PENDING forever.)  Batches run side by side on the
# cluster instead.  Rules with threads > 1 ask for their CPUs with cpus_per_task below.
cores: 1
# cheap rules (localrules in the workflow) run on the submit host with this many cores
local-cores: 2
latency-wait: 60
restart-times: 0
# resume an interrupted run: re-run jobs whose outputs were left incomplete
rerun-incomplete: true
printshellcmds: true
show-failed-logs: true

# ---- executor settings (snakemake-executor-plugin-slurm) ----
# no accounting database: plain sacct fails and the plugin would wait forever -> use squeue
slurm-status-command: squeue
# no account unless OBSSTUDY_SLURM_ACCOUNT is set (note: 2.8.0 still logs an account-guessing
# warning; harmless)
slurm-no-account: ?not os.environ.get("OBSSTUDY_SLURM_ACCOUNT")
slurm-init-seconds-before-status-checks: 20
seconds-between-status-checks: 10

# ---- resources ----
# every job asks for memory and a time limit (without a memory request a job may be given the
# whole node); the rules declare their own mem_mb/runtime, these are fallbacks
default-resources:
  mem_mb: 1000
  runtime: 30
  ?if os.environ.get("OBSSTUDY_SLURM_PARTITION"):
    slurm_partition: ?repr(os.environ["OBSSTUDY_SLURM_PARTITION"])
  ?if os.environ.get("OBSSTUDY_SLURM_ACCOUNT"):
    slurm_account: ?repr(os.environ["OBSSTUDY_SLURM_ACCOUNT"])

# ---- per-rule cluster settings (threads, mem_mb, runtime come from the rules) ----
set-resources:
  classify:
    cpus_per_task: 2          # = its threads (--cores 1 would otherwise request 1 CPU)

# ---- batching: one cluster job does minutes of work, not seconds ----
# Each model's grid job, its simulation jobs and its linearity figure form one connected
# unit; a cluster job runs OBSSTUDY_SLURM_GROUP_SIZE (default 4) such units one after another.
# The default study (60 models) becomes 15 batches, the quick study (8 models) 2.
# Override on the command line with --group-components sim=N.
groups:
  grid: sim
  simulate: sim
  linearity_figure: sim
group-components:
  sim: ?int(os.environ.get("OBSSTUDY_SLURM_GROUP_SIZE") or 4)
