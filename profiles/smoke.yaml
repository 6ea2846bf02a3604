# Tests: seconds per stage. Only the keys that differ from params.yaml.
sim:
  scale: 16
  sites: [trails, vegetation]
  world:
    size_m: 14.0
    resolution_m: 0.03
  drive:
    straight_s: 12.0
    idle_start_s: 2.0
    idle_end_s: 1.0
    margin_m: 3.0
  campus:
    size_m: [30.0, 20.0]
    resolution_m: 0.06
patches:
  patch:
    size_px: 16
train:
  crossval:
    block_m: 2.5
    epochs: 1
    batch_size: 16
    save_models: none
  bootstrap:
    block_m: 2.5
    n_boot: 200
