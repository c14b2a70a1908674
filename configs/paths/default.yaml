# Everything a run writes lives under Hydra's output dir; nothing depends on the working directory.
root_dir: ${oc.env:PROJECT_ROOT,.}
output_root: ${paths.root_dir}/outputs
output_dir: ${hydra:runtime.output_dir}
