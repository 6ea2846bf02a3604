# Three times the default's ground and driving, at the default's resolution and training settings:
# how much of the spatial-split result is the size of the campaign, under both of the paper's
# 5-fold splits. Runs on a CPU (hours on 2 cores: 20 networks on 3x the POIs). Only the keys that
# differ.
sim:
  world:
    size_m: 76.0                # 3x the area of the default's 44 m sites
  drive:
    straight_s: 270.0           # 3x the straight driving per site: about 1230 POIs each
train:
  crossval:
    folds: 5
    splits: [random, spatial]
