# snakemake --profile examples/cohort/profiles/slurm --config subjects=... build=...
# Needs the executor plugin: pip install snakemake-executor-plugin-slurm
executor: slurm
jobs: 200                  # at most this many subject steps queued at once
keep-going: true           # a failing subject does not stop the others
rerun-incomplete: true
retries: 1                 # one retry for pre-empted/timed-out jobs
latency-wait: 60           # shared file systems are slow to show new files
default-resources:
  slurm_partition: "compute"   # change to your partition
  slurm_account: "myproject"   # change to your account (or remove)
  runtime: 30                  # minutes per step
  mem_mb: 4000
  cpus_per_task: 1
set-resources:
  tetmesh:
    runtime: 60
    mem_mb: 8000
