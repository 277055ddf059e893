# snakemake --profile workflow/profiles/local: one machine, every core, one thread per job (two
# patients at a time on two cores run faster than one patient on both: the stages scale to 1.4-1.7x).
cores: all
rerun-incomplete: true
keep-going: true
