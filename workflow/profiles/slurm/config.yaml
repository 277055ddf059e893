# snakemake --profile workflow/profiles/slurm: one SLURM job per stage and patient, sized by the
# rule's threads and its mem_mb / runtime (minutes), which workflow/Snakefile computes per patient
# from the measured peaks (README, "Cohorts"). Add --account/--partition for your site below.
cluster: "mkdir -p slurm && sbatch --parsable --job-name=lungmps-{rule} --cpus-per-task={threads} --mem={resources.mem_mb} --time={resources.runtime} --output=slurm/{rule}-%j.out"
cluster-cancel: scancel
jobs: 100
# the threads a job may ask for (each job is its own allocation; this only lifts the local cap)
cores: 256
latency-wait: 60
restart-times: 1
rerun-incomplete: true
keep-going: true
# Threads per job on a cluster node (the local default is 1: two patients share a laptop's two cores).
set-threads:
  - segment=2
  - segment_end=2
  - register=4
  - voxelize=2
  - simulate=4
  - compare=2
