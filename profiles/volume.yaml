# Three times the default's ground and driving, at the default's resolution and training settings:
# how much of the spatial-split result is the size of the campaign. CPU, about 35 min on the
# 2-core machine (simulate to labels 13 min, train 18 min). Only the keys that differ.
sim:
  world:
    size_m: 76.0                # 3x the area of the default's 44 m sites
  drive:
    straight_s: 270.0           # 3x the straight driving per site: about 1230 POIs each
