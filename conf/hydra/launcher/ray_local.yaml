# Hydra's Ray launcher (hydra-ray-launcher 1.2.2) with fipwc's defaults: `hydra/launcher=ray_local`, every job a
# Ray task on a local Ray instance that the sweep starts and stops. Install with: pip install -e ".[ray]".
# Each job is a task of ray.remote.num_cpus CPUs, which fipwc sets from the job's threads unless the command line
# sets it: `threads=N` when given, else cores // jobs (cores: ray.init.num_cpus, or this machine's), so that
# Ray runs as many jobs at once as fit; each job sizes its thread pools by it. (The plugin's own
# `hydra/launcher=ray` gets the same rule, and 1 CPU per job once ray.init.address names a running cluster.)
# Not named ray.yaml: a file of the plugin's name is matched against its schema, a deprecated Hydra behaviour.
defaults:
  - ray

ray:
  init:
    address: null            # null: start a local instance; HOST:PORT or auto: join a running Ray cluster
    num_cpus: null           # CPUs of the local instance (null: every core of this machine)
    include_dashboard: false # no dashboard web server for a sweep
  remote: {}                 # ray.remote options per job; num_cpus is set from the job's threads (above)
