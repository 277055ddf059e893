#!/usr/bin/env python3
"""Snakemake's cluster-status command for SLURM: prints running, success or failed for the job id that
`sbatch --parsable` gave (its first field). A job that failed, was cancelled (scancel, pre-emption),
ran out of time or memory, or lost its node is failed, so that the workflow stops naming the rule,
the patient and the job's log instead of waiting for it. scontrol knows a job while slurmctld keeps it
(MinJobAge, 300 s by default); sacct afterwards, where the cluster keeps accounting."""
import subprocess
import sys

RUNNING = {"PENDING", "CONFIGURING", "RUNNING", "COMPLETING", "SUSPENDED", "REQUEUED", "REQUEUE_HOLD", "REQUEUE_FED", "RESIZING",
           "SIGNALING", "STAGE_OUT", "STOPPED", "RESV_DEL_HOLD"}
SUCCESS = {"COMPLETED"}


def run(cmd):
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    except (OSError, subprocess.TimeoutExpired):
        return ""
    return p.stdout if p.returncode == 0 else ""


def state_of(jobid):
    out = run(["scontrol", "show", "job", "-o", jobid])
    for field in out.split():
        if field.startswith("JobState="):
            return field.split("=", 1)[1]
    out = run(["sacct", "-X", "-n", "-P", "-j", jobid, "-o", "State"])
    for line in out.splitlines():
        if line.strip():
            return line.split()[0].rstrip("+")
    return ""


def main():
    if len(sys.argv) < 2:
        print("usage: status.py JOBID", file=sys.stderr)
        return 1
    jobid = sys.argv[1].split(";")[0].strip()
    state = state_of(jobid)
    if state in RUNNING:
        print("running")
    elif state in SUCCESS:
        print("success")
    else:
        # FAILED, CANCELLED, TIMEOUT, OUT_OF_MEMORY, NODE_FAIL, PREEMPTED, BOOT_FAIL, DEADLINE; or a job
        # neither scontrol nor sacct knows any more (it cannot be running).
        print(f"lungmps: SLURM job {jobid} is {state or 'unknown to scontrol and sacct'}", file=sys.stderr)
        print("failed")
    return 0


if __name__ == "__main__":
    sys.exit(main())
