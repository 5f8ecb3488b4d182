runs: 10000         # Monte Carlo runs per study (the paper: 10,000)
chunk_size: 1000    # runs per Parquet part file; results do not depend on it
workers: 1          # processes simulating chunks in parallel; results do not depend on it
resume: false       # skip chunks already written
rerun: false        # recompute a study even if a complete one with the same identity is stored
studies_dir: ${out_dir}/studies  # studies are stored by config hash under here
record: false       # keep full trajectories (memory heavy)
bootstrap: 2000     # bootstrap resamples for the 95% CI of the mean
progress: true
reuse_any_label: true  # a label changes no number: a stored study of the same identity under another label is reused
shards: 1           # split the study's runs into this many shards, computed by separate processes or machines
shard: null         # the shard this process computes (0..shards-1), e.g. a sweep mc.shard='range(0,16)'; null: all
backend: local      # local: this process (or mc.workers processes); ray: Ray tasks on a local instance or a cluster
ray_address: null   # backend=ray: null starts a local Ray with mc.workers CPUs; auto or ray://host:10001 joins a cluster
