# snakemake --profile workflow/profiles/slurm: one SLURM job per stage and patient, sized by the
# rule's threads and its mem_mb / runtime (minutes), which workflow/Snakefile computes per patient
# from the measured peaks (README, "Cohorts"); a rule's threads are capped by the CPUs of the
# default partition's largest node (sinfo), so that no job waits for a node that cannot exist.
# For Snakemake 7 (Debian 12's 7.21: `cluster:` submission; Snakemake 8 replaced it by executor
# plugins). Add --account/--partition for your site below.
cluster: "mkdir -p slurm && sbatch --parsable --job-name=lungmps-{rule}-{wildcards.patient} --cpus-per-task={threads} --mem={resources.mem_mb} --time={resources.runtime} --output=slurm/{rule}-{wildcards.patient}-%j.out"
# running / success / failed from scontrol or sacct: a job that fails, is cancelled, runs out of
# time or memory fails the workflow at once, naming the rule, the patient and the logs.
cluster-status: status.py
cluster-cancel: scancel
max-status-checks-per-second: 2
jobs: 100
# the threads a job may ask for (each job is its own allocation; this only lifts the local cap)
cores: 256
latency-wait: 60
# a failed job is reported, not silently submitted again
restart-times: 0
rerun-incomplete: true
keep-going: true
