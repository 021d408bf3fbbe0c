# The embedded default: procedural cabinets from the committed catalog data/cabinets/default.json
# (25 cabinets, fixed 15 train / 10 test split). catalog=generated builds a family of n cabinets from family_seed.
source: procedural
catalog: default
split: train
split_id: 0        # 0 = fixed split; 1..3 = the random splits of the paper's Table II
train_size: 15     # 5 | 10 | 15
ids: []            # explicit ids, e.g. [proc-0003, proc-0011]; overrides split
n: 25
family_seed: 0
