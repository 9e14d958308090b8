# snakemake --profile examples/cohort/profiles/local --config subjects=... build=...
cores: 2
keep-going: true
printshellcmds: false
rerun-incomplete: true
